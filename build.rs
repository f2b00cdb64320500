// torch-sys links libtorch dynamically but puts no rpath into the final binary; without one
// every binary and test needs LD_LIBRARY_PATH. torch-sys exports its library folder through its
// `links = "tch"` metadata, which reaches this script as DEP_TCH_LIBTORCH_LIB.
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        let lib = std::fs::canonicalize(&lib).unwrap_or_else(|_| lib.into());
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
