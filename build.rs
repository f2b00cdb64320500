// torch-sys links libtorch dynamically but puts no rpath into the final binary; without one
// every binary and test needs LD_LIBRARY_PATH. torch-sys exports its library folder through its
// `links = "tch"` metadata, which reaches this script as DEP_TCH_LIBTORCH_LIB.
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        let lib = std::fs::canonicalize(&lib).unwrap_or_else(|_| lib.into());
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
    // The orchestrator never calls libtorch, yet every binary is linked against it (torch-sys
    // names the libraries for all). The linker's garbage collection drops the code nothing
    // calls, and `--as-needed` then leaves libtorch out, but only once tch's C++ shim keeps
    // its symbols to itself: inline libtorch functions that the shim's objects define are
    // also defined by libtorch_cpu.so, so an executable would export them for interposition,
    // which keeps them, and what they call, alive.
    println!("cargo:rustc-link-arg-bin=orchestrate=-Wl,--exclude-libs,ALL");
}
