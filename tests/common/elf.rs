//! What an ELF binary links: for the checks that the command line loads no libtorch (0.3-0.6 s
//! per process), in the real binary and in the test and bench binaries that stand in for it.

/// The shared libraries an ELF binary names (its DT_NEEDED entries), by binutils' `readelf`.
pub fn needed_libraries(binary: &std::path::Path) -> Vec<String> {
    let out = std::process::Command::new("readelf")
        .arg("--dynamic")
        .arg(binary)
        .output()
        .expect("readelf (binutils, which gcc brings) runs");
    assert!(
        out.status.success(),
        "readelf -d {} failed: {out:?}",
        binary.display()
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains("(NEEDED)"))
        .filter_map(|l| Some(l.split_once('[')?.1.trim_end_matches(']').to_string()))
        .collect()
}

/// Whether any of `libraries` is libtorch's.
pub fn names_libtorch(libraries: &[String]) -> bool {
    libraries
        .iter()
        .any(|l| l.starts_with("libtorch") || l.starts_with("libc10"))
}
