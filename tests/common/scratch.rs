//! The one scratch-folder helper of the tests and benchmarks (`tests/common` and
//! `tests/testbed` both include this file).

use std::path::{Path, PathBuf};

/// An empty scratch folder for one test, `orchestrate-<name>-<pid>` under the temp folder. A
/// test removes it when it passes, so that a failing one leaves its files to look at.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn scratch(name: &str) -> PathBuf {
    scratch_in(&std::env::temp_dir(), name)
}

/// The same under `root` (a benchmark's RAM disk, say).
#[allow(dead_code)]
pub fn scratch_in(root: &Path, name: &str) -> PathBuf {
    let dir = root.join(format!("orchestrate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
