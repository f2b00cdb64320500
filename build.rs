// torch-sys links libtorch dynamically but puts no rpath into the final binary; without one
// every binary and test needs LD_LIBRARY_PATH. torch-sys exports its library folder through its
// `links = "tch"` metadata, which reaches this script as DEP_TCH_LIBTORCH_LIB.
fn main() {
    commit();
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
    // The test and bench binaries that stand in for the command line (tests/processes.rs,
    // benches/engine.rs) too; those that call libtorch keep it.
    println!("cargo:rustc-link-arg-tests=-Wl,--exclude-libs,ALL");
    println!("cargo:rustc-link-arg-benches=-Wl,--exclude-libs,ALL");
}

/// `ORCHESTRATE_COMMIT` for `orchestrate --version`: the short hash and date of the commit built
/// from, or "no commit" outside a git checkout (a source tarball). Rerun when HEAD moves: on a
/// checkout or a commit (the branch's ref, loose or packed).
fn commit() {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        let dir = std::path::Path::new(&dir);
        println!("cargo:rerun-if-changed={}", dir.join("HEAD").display());
        println!(
            "cargo:rerun-if-changed={}",
            dir.join("packed-refs").display()
        );
        if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
            println!("cargo:rerun-if-changed={}", dir.join(branch).display());
        }
    }
    let commit = git(&["log", "-1", "--format=%h %cs"]).unwrap_or_else(|| "no commit".into());
    println!("cargo:rustc-env=ORCHESTRATE_COMMIT={commit}");
}
