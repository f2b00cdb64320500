//! The Slurm executor: the scheduler stays here with its DAG (as Snakemake's executor does)
//! and each task that must run becomes one `sbatch` job, submitted when its inputs are built.
//! The job runs the caller's command (`orchestrate build-key FILE KEY`), which rebuilds that
//! one task into the shared store under its key's lock, with the local staging rules: a job
//! killed halfway leaves a dead staging folder, never half an artifact.
//!
//! One `squeue` call per poll interval answers for every job of the run. A job not in the
//! answer yet, right after submission, is pending; one gone from it is judged by the store
//! (Slurm without accounting forgets finished jobs): built if its key is there.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use petgraph::graph::NodeIndex;

mod cluster;
mod spec;
mod submit;
mod text;

pub use cluster::Partition;
use spec::sbatch_time;
pub use spec::{Resources, SlurmSpec};
use submit::{ARRAY_GATHER, Reply, Submission};
pub use text::{
    Accounting, JobId, JobState, controller_unreachable, job_name, parse_job_id, parse_sacct,
    parse_squeue, shell_word,
};

use crate::engine::{Dag, Executor, Key, Observer, Outcome, Store, Task};

/// Builds the job's command line for a key and the CPUs it is given.
pub type JobCommand = dyn Fn(&Key, usize) -> Vec<String> + Send + Sync;

/// A job this run submitted, and what the last poll said of it.
struct Job {
    state: JobState,
    /// Why it waits, while it is pending.
    reason: Option<String>,
    submitted: Instant,
    /// Whether a poll has listed it: until then, absence means pending.
    seen: bool,
}

#[derive(Default)]
struct Jobs {
    by_id: BTreeMap<JobId, Job>,
    /// Set once the run is being cancelled: no new submissions.
    cancelled: bool,
}

/// How long a job may be absent from `squeue` after its submission and still count as
/// pending.
const SUBMISSION_GRACE: Duration = Duration::from_secs(30);

/// How often a job the controller lost before it started is submitted again.
const RESUBMISSIONS: usize = 3;

/// The longest pause between submissions while the controller does not answer (1, 2, 4, ...
/// seconds: about a minute in all, what a controller takes to restart).
const CONTROLLER_PATIENCE: Duration = Duration::from_secs(32);

/// Whether a job that stored nothing never started: the controller forgot it and the node
/// never wrote its log (Slurm creates the output file when the job starts).
fn lost_before_start(state: &JobState, log: &Path) -> bool {
    *state == JobState::Forgotten && !log.exists()
}

pub struct Slurm {
    spec: SlurmSpec,
    /// What the partition can give one job; none where `sinfo` could not say.
    partition: Option<Partition>,
    run: String,
    logs: PathBuf,
    command: Box<JobCommand>,
    jobs: Mutex<Jobs>,
    polled: Condvar,
    /// What the run's Slurm calls cost, for its summary.
    costs: Mutex<Costs>,
    /// Whether `sacct` answers (none until first asked): clusters without accounting
    /// storage have the command but no data.
    sacct: Mutex<Option<bool>>,
    /// With `executor.arrays`: the submissions waiting to go out together, each with where
    /// its job's id goes.
    batch: Mutex<Vec<(Submission, Reply)>>,
    batched: Condvar,
}

/// Seconds spent in the Slurm client calls of a run.
#[derive(Default)]
struct Costs {
    sbatch: Vec<f64>,
    squeue: Vec<f64>,
}

impl Slurm {
    /// An executor for one run, named `run` in its jobs' names; job logs go under `logs`.
    pub fn new(
        spec: SlurmSpec,
        run: String,
        logs: PathBuf,
        command: Box<JobCommand>,
    ) -> Result<Arc<Slurm>> {
        spec.validate()?;
        let partition = match sinfo() {
            Ok(text) => {
                let p = cluster::partition(&text, spec.partition.as_deref())?;
                spec.check_against(&p)?;
                eprintln!(
                    "slurm: partition `{}`: its largest node has {} CPUs and {} MB, {}; \
                     requests are capped to that",
                    p.name,
                    p.cpus,
                    p.memory_mb,
                    p.time_limit_s
                        .map_or("no time limit".to_string(), |l| format!(
                            "jobs up to {}",
                            sbatch_time(l)
                        ))
                );
                Some(p)
            }
            Err(e) => {
                eprintln!("slurm: {e:#}; requests are not capped to the nodes");
                None
            }
        };
        std::fs::create_dir_all(&logs)
            .with_context(|| format!("cannot create {}", logs.display()))?;
        let slurm = Arc::new(Slurm {
            spec,
            partition,
            run,
            logs,
            command,
            jobs: Mutex::new(Jobs::default()),
            polled: Condvar::new(),
            costs: Mutex::new(Costs::default()),
            sacct: Mutex::new(None),
            batch: Mutex::new(Vec::new()),
            batched: Condvar::new(),
        });
        if slurm.spec.arrays {
            let submitter = Arc::downgrade(&slurm);
            std::thread::spawn(move || {
                while let Some(slurm) = submitter.upgrade() {
                    let waiting = slurm.batch.lock().unwrap();
                    let (waiting, _) = slurm
                        .batched
                        .wait_timeout_while(waiting, Duration::from_secs(1), |b| b.is_empty())
                        .unwrap();
                    let any = !waiting.is_empty();
                    drop(waiting);
                    if any {
                        std::thread::sleep(ARRAY_GATHER);
                        slurm.submit_batch();
                    }
                }
            });
        }
        let poller = Arc::downgrade(&slurm);
        std::thread::spawn(move || {
            while let Some(slurm) = poller.upgrade() {
                let interval = Duration::from_secs_f64(slurm.spec.poll_seconds);
                slurm.poll();
                drop(slurm);
                std::thread::sleep(interval);
            }
        });
        Ok(slurm)
    }

    /// What the run's Slurm calls cost: `N sbatch calls, X s in all (median Y ms); M squeue
    /// polls, ...`.
    pub fn summary(&self) -> String {
        let costs = self.costs.lock().unwrap();
        let describe = |calls: &[f64], what: &str| {
            let mut sorted = calls.to_vec();
            sorted.sort_by(f64::total_cmp);
            let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
            format!(
                "{} {what}, {:.1} s in all (median {:.0} ms)",
                calls.len(),
                calls.iter().sum::<f64>(),
                median * 1e3
            )
        };
        format!(
            "{}; {}",
            describe(&costs.sbatch, "sbatch calls"),
            describe(&costs.squeue, "squeue polls")
        )
    }

    /// The job's accounting, where the cluster keeps it.
    fn accounting(&self, id: &str) -> Option<Accounting> {
        if *self.sacct.lock().unwrap() == Some(false) {
            return None;
        }
        let out = Command::new("sacct")
            .args(["--noheader", "--parsable2"])
            .args(["--format=JobID,State,ExitCode,Elapsed,MaxRSS"])
            .arg(format!("--jobs={id}"))
            .output();
        let answered = out.as_ref().is_ok_and(|o| o.status.success());
        let mut known = self.sacct.lock().unwrap();
        if !answered {
            if known.is_none() {
                let why = out.map_or_else(
                    |e| e.to_string(),
                    |o| String::from_utf8_lossy(&o.stderr).trim().to_string(),
                );
                eprintln!("slurm: no job accounting ({why}); manifests say nothing of the jobs");
            }
            *known = Some(false);
            return None;
        }
        *known = Some(true);
        parse_sacct(&String::from_utf8_lossy(&out.ok()?.stdout), id)
    }

    /// The ids of the jobs this run submitted that have not finished.
    pub fn outstanding(&self) -> Vec<JobId> {
        let jobs = self.jobs.lock().unwrap();
        jobs.by_id
            .iter()
            .filter(|(_, j)| matches!(j.state, JobState::Active(_) | JobState::Unknown))
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Cancels every job of the run that has not finished, and submits no more.
    pub fn cancel_all(&self) {
        let ids = {
            let mut jobs = self.jobs.lock().unwrap();
            jobs.cancelled = true;
            drop(jobs);
            self.outstanding()
        };
        if !ids.is_empty() {
            let _ = Command::new("scancel").args(&ids).status();
        }
        self.polled.notify_all();
    }

    /// One `squeue` call for every job of the run.
    fn poll(&self) {
        if self.jobs.lock().unwrap().by_id.is_empty() {
            return;
        }
        let clock = Instant::now();
        let out = Command::new("squeue")
            .args(["--noheader", "--array", "--states=all", "--format=%i|%T|%r"])
            .arg(format!("--user={}", current_user()))
            .output();
        let took = clock.elapsed().as_secs_f64();
        self.costs.lock().unwrap().squeue.push(took);
        let Ok(out) = out else { return };
        if !out.status.success() {
            return;
        }
        let states = parse_squeue(&String::from_utf8_lossy(&out.stdout));
        let mut jobs = self.jobs.lock().unwrap();
        let mut stuck = Vec::new();
        for (id, job) in jobs.by_id.iter_mut() {
            match states.get(id) {
                Some((state, reason)) => {
                    job.state = state.clone();
                    job.reason = reason.clone();
                    job.seen = true;
                    let waiting = matches!(state, JobState::Active(s) if s == "PENDING");
                    if let Some(r) = reason.as_deref().filter(|_| waiting) {
                        if let Some(change) = cluster::hopeless(r) {
                            job.state = JobState::Failed(format!(
                                "PENDING ({r}), which does not clear by itself: {change}"
                            ));
                            stuck.push(id.clone());
                        }
                    }
                }
                None if job.seen || job.submitted.elapsed() > SUBMISSION_GRACE => {
                    if matches!(job.state, JobState::Active(_) | JobState::Unknown) {
                        job.state = JobState::Forgotten;
                    }
                }
                None => {}
            }
        }
        drop(jobs);
        if !stuck.is_empty() {
            let _ = Command::new("scancel").args(&stuck).status();
        }
        self.polled.notify_all();
    }

    /// Waits for the job's end, telling the observer its state as it changes.
    fn wait(&self, id: &str, task: &Task, observer: &dyn Observer) -> JobState {
        let mut shown = None;
        let mut jobs = self.jobs.lock().unwrap();
        loop {
            let job = &jobs.by_id[id];
            match &job.state {
                JobState::Completed | JobState::Failed(_) | JobState::Forgotten => {
                    return job.state.clone();
                }
                state => {
                    let text = match (state, &job.reason) {
                        (JobState::Active(s), Some(r)) => format!("{s} ({r})"),
                        (JobState::Active(s), None) => s.clone(),
                        _ => "PENDING".to_string(),
                    };
                    if shown.as_ref() != Some(&text) {
                        observer.status(task, &format!("slurm job {id} {text}"));
                        shown = Some(text);
                    }
                }
            }
            if jobs.cancelled {
                return JobState::Failed("CANCELLED".to_string());
            }
            jobs = self.polled.wait(jobs).unwrap();
        }
    }
}

/// Every node with its partition, CPUs, memory and the partition's time limit.
fn sinfo() -> Result<String> {
    let out = Command::new("sinfo")
        .args(["--Node", "--noheader", "--format=%P|%c|%m|%l"])
        .output()
        .context("cannot run sinfo")?;
    if !out.status.success() {
        bail!(
            "sinfo failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn current_user() -> String {
    std::env::var("USER")
        .ok()
        .filter(|u| !u.is_empty())
        .unwrap_or_else(|| {
            // SAFETY: getuid has no preconditions.
            unsafe { libc::getuid() }.to_string()
        })
}

/// The last `lines` lines of a file, or a note that it cannot be read.
fn tail(path: &Path, lines: usize) -> String {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            let all: Vec<&str> = text.lines().collect();
            all[all.len().saturating_sub(lines)..].join("\n")
        }
        Err(e) => format!("(no log at {}: {e})", path.display()),
    }
}

impl Executor for Slurm {
    fn grant(&self, _threads: usize, _budget: usize) -> usize {
        // Each job brings its own CPUs: the budget counts jobs in flight.
        1
    }

    fn execute(
        &self,
        dag: &Dag,
        store: &Store,
        i: NodeIndex,
        _threads: usize,
        observer: &dyn Observer,
    ) -> Outcome {
        let task = dag.task(i);
        if store.contains(&task.key) {
            return Outcome::BuiltElsewhere;
        }
        if self.jobs.lock().unwrap().cancelled {
            return cancelled();
        }
        observer.started(task);
        let log = self.logs.join(format!("{}.log", task.key));
        let clock = Instant::now();
        let mut resubmitted = 0;
        let (id, state) = loop {
            let id = match self.submit(task, &log) {
                Ok(id) => id,
                Err(e) => {
                    return Outcome::Failed {
                        error: format!("{e:#}"),
                        log: None,
                    };
                }
            };
            self.jobs.lock().unwrap().by_id.insert(
                id.clone(),
                Job {
                    state: JobState::Unknown,
                    reason: None,
                    submitted: Instant::now(),
                    seen: false,
                },
            );
            let state = self.wait(&id, task, observer);
            let lost = !store.contains(&task.key) && lost_before_start(&state, &log);
            if !lost || resubmitted == RESUBMISSIONS || self.jobs.lock().unwrap().cancelled {
                break (id, state);
            }
            resubmitted += 1;
            let note = format!(
                "slurm job {id} was lost by the controller before it started (no job log); \
                 submitting it again ({resubmitted} of {RESUBMISSIONS})"
            );
            eprintln!("slurm: {}: {note}", task.label());
            observer.status(task, &note);
        };
        if store.contains(&task.key) {
            if let Some(accounting) = self.accounting(&id) {
                let record = serde_json::json!({ "slurm": accounting });
                if let Err(e) = store.record_executor(&task.key, record) {
                    eprintln!(
                        "slurm: {}: the job's accounting not recorded: {e:#}",
                        task.label()
                    );
                }
            }
            return Outcome::Built {
                seconds: clock.elapsed().as_secs_f64(),
            };
        }
        if self.jobs.lock().unwrap().cancelled {
            return cancelled();
        }
        let how = match state {
            JobState::Failed(s) => format!("slurm job {id} ended {s}"),
            _ if resubmitted > 0 => format!(
                "slurm job {id} was lost before it started, after {resubmitted} resubmissions"
            ),
            _ => format!("slurm job {id} ended without storing {}", task.key),
        };
        Outcome::Failed {
            error: format!("{how}; the end of its log:\n{}", tail(&log, 20)),
            log: Some(log),
        }
    }

    fn stop(&self) {
        self.cancel_all();
    }
}

fn cancelled() -> Outcome {
    Outcome::Skipped {
        because: "the run was stopped, its Slurm jobs cancelled".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_forgotten_job_without_a_log_is_lost() {
        let dir = std::env::temp_dir().join(format!("orchestrate-lost-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("job.log");
        assert!(lost_before_start(&JobState::Forgotten, &log));
        assert!(!lost_before_start(&JobState::Completed, &log));
        std::fs::write(&log, "started").unwrap();
        assert!(!lost_before_start(&JobState::Forgotten, &log), "it started");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
