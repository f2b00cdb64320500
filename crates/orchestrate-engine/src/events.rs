//! What a run tells the person watching it, and what became of each task: the events the
//! scheduler and a task's build both report.

use std::path::PathBuf;

use serde::Serialize;

use super::dag::Task;
use super::stage::ProgressSink;

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    /// Found in the store; nothing ran.
    Cached,
    /// Another process built it while this one waited for the key's lock.
    BuiltElsewhere,
    Built {
        seconds: f64,
    },
    Failed {
        error: String,
        log: Option<PathBuf>,
    },
    Skipped {
        because: String,
    },
}

impl Outcome {
    pub fn is_failure(&self) -> bool {
        matches!(self, Outcome::Failed { .. } | Outcome::Skipped { .. })
    }
}

/// What a run tells the person watching it. Called from worker threads.
pub trait Observer: Sync {
    /// Before anything runs: how many tasks run and how many are cached, and the wall time the
    /// run is expected to take (`critical::expected`).
    fn begin(&self, _to_run: usize, _cached: usize, _expected_seconds: f64) {}
    fn started(&self, _task: &Task) {}
    fn progress(&self, _task: &Task, _done: u64, _total: u64) {}
    fn status(&self, _task: &Task, _text: &str) {}
    fn finished(&self, _task: &Task, _outcome: &Outcome) {}
}

/// An observer that drops what it is told: a run's events or a stage's progress, where no
/// person watches (a Slurm job, a partial report, tests).
pub struct Quiet;

impl Observer for Quiet {}

impl ProgressSink for Quiet {
    fn progress(&self, _: u64, _: u64) {}
    fn status(&self, _: &str) {}
}
