//! Traces: what the engine records about each build, and what `plan` compares against.

use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::key::Key;

/// Written beside every artifact. Everything needed to know how it was made.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub key: Key,
    pub stage: String,
    pub version: u32,
    pub params: Json,
    pub inputs: Vec<InputTrace>,
    /// The stage instances (`variant/name`) this artifact was built for.
    pub labels: Vec<String>,
    pub outputs: Vec<String>,
    pub tool_version: String,
    pub started: String,
    pub finished: String,
    pub seconds: f64,
    /// The threads the scheduler granted, and the CPU seconds the stage used (its threads and
    /// the processes it ran); absent in manifests written before they were recorded.
    #[serde(default)]
    pub threads: Option<usize>,
    #[serde(default)]
    pub cpu_seconds: Option<f64>,
    pub host: String,
    /// The stage's log, relative to the artifact folder.
    pub log: String,
    /// What the stage measured of its own run (a training's samples per second): a build's,
    /// not the key's, so it is kept here and not in the output.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<Json>,
    /// What the executor that ran the build recorded of it afterwards (a Slurm job's
    /// accounting); absent for builds in process.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub executor: Option<Json>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct InputTrace {
    pub role: String,
    pub key: Key,
    /// `task <label>` or `file <path>`: where the input came from, for people.
    pub from: String,
}

/// The newest key built under a label.
#[derive(Serialize, Deserialize)]
pub struct LabelTrace {
    pub label: String,
    pub key: Key,
    /// How long that build took, for the scheduler's estimates even after `gc`.
    #[serde(default)]
    pub seconds: Option<f64>,
}

/// The last build of a label that failed, kept until one succeeds: what `show` says of a stage
/// that has no artifact.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FailureTrace {
    pub label: String,
    pub key: Key,
    pub error: String,
    /// Its log, in the staging folder the failure left behind (until the next build of the key
    /// or `gc` removes it).
    pub log: std::path::PathBuf,
}

/// This machine's name, asked once per process.
pub fn hostname() -> String {
    static NAME: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    NAME.get_or_init(ask_hostname).clone()
}

fn ask_hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length and gethostname NUL-terminates within it.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|b| *b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// A run of an experiment as `run` recorded it, one per experiment file and variation, the
/// latest kept: the roots `gc` keeps (as Nix keeps its GC roots) and the columns `runs` tables.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunTrace {
    /// The experiment file as given.
    pub file: String,
    /// The stem of its labels (`peg`, `peg+render.frames=2`).
    pub stem: String,
    /// Its `--set`s as written.
    pub sets: Vec<String>,
    pub finished: String,
    pub ok: bool,
    /// Every task the run's DAG held: its first label, its kind and its key.
    pub tasks: Vec<RunTask>,
}

impl RunTrace {
    /// What one run of `file` under labels `stem` is, whichever path named the file: a later
    /// run with the same replaces it.
    pub fn id_of(file: &str, stem: &str) -> (std::path::PathBuf, String) {
        let path = std::path::absolute(file).unwrap_or_else(|_| file.into());
        (path, stem.to_string())
    }

    pub fn id(&self) -> (std::path::PathBuf, String) {
        Self::id_of(&self.file, &self.stem)
    }

    /// Whether it is a run of `file`, whichever path named it.
    pub fn is_of(&self, file: &std::path::Path) -> bool {
        std::path::absolute(file).is_ok_and(|f| f == self.id().0)
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunTask {
    pub label: String,
    pub stage: String,
    pub key: Key,
}
