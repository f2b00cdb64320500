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
use serde::{Deserialize, Serialize};

mod cluster;

pub use cluster::Partition;

use crate::engine::stage::{ALL_THREADS, Reservation};
use crate::engine::{Dag, Executor, Key, Observer, Outcome, Store, Task};

/// `executor:` in an experiment: how its stages are submitted to Slurm.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SlurmSpec {
    #[serde(default)]
    pub partition: Option<String>,
    #[serde(default)]
    pub account: Option<String>,
    /// Further `sbatch` options as written, such as `--qos=short` or `--gres=gpu:1`.
    #[serde(default)]
    pub sbatch: Vec<String>,
    /// CPUs for a stage that uses all it is given (libtorch, render, the corpus); a stage
    /// that declares fewer threads asks for those.
    #[serde(default = "default_cpus")]
    pub cpus: usize,
    /// `mem` and `time` by stage kind (`finetune`, `policy`, ...) or `default`, over what
    /// each stage reserves (the learning stages a day and 8 GB, the policy and the corpus 2
    /// hours and 4 GB, the rest an hour and 2 GB).
    #[serde(default)]
    pub resources: BTreeMap<String, Resources>,
    /// Seconds between two `squeue` calls.
    #[serde(default = "default_poll")]
    pub poll_seconds: f64,
    /// Submit the stage instances of one kind that become ready together and ask for the same
    /// CPUs, memory and time as one job array (`sbatch --array`): one call for a sweep's wave
    /// instead of one per instance.
    #[serde(default)]
    pub arrays: bool,
}

fn default_cpus() -> usize {
    4
}
fn default_poll() -> f64 {
    2.0
}

impl Default for SlurmSpec {
    fn default() -> Self {
        SlurmSpec {
            partition: None,
            account: None,
            sbatch: Vec::new(),
            cpus: default_cpus(),
            resources: BTreeMap::new(),
            poll_seconds: default_poll(),
            arrays: false,
        }
    }
}

/// A job's memory (`sbatch --mem`, such as `4G`) and time limit (`--time`, such as `2:00:00`).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Resources {
    #[serde(default)]
    pub mem: Option<String>,
    #[serde(default)]
    pub time: Option<String>,
}

impl SlurmSpec {
    pub fn validate(&self) -> Result<()> {
        if self.cpus == 0 {
            bail!("executor.cpus: a job needs at least one CPU");
        }
        if !(self.poll_seconds.is_finite() && self.poll_seconds > 0.0) {
            bail!(
                "executor.poll_seconds: {} is not a positive number of seconds",
                self.poll_seconds
            );
        }
        Ok(())
    }

    /// The CPUs a stage kind's job asks for, given the threads the stage declares: at most
    /// `executor.cpus` and what the partition's largest node has. A stage given fewer CPUs
    /// than its numerics' threads runs them all the same (its bytes depend on its key), slower.
    pub fn cpus_for(&self, threads: usize, partition: Option<&Partition>) -> usize {
        let most = self
            .cpus
            .min(partition.map_or(usize::MAX, |p| p.cpus.max(1)));
        if threads == ALL_THREADS {
            most
        } else {
            threads.clamp(1, most)
        }
    }

    /// The experiment's own `mem` and `time` that no node of `partition` can give: refused
    /// before anything is submitted, since such a job would wait for ever.
    pub fn check_against(&self, partition: &Partition) -> Result<()> {
        for (kind, r) in &self.resources {
            if let Some(mem) = &r.mem {
                let mb = cluster::memory_mb(mem).with_context(|| {
                    format!(
                        "executor.resources.{kind}.mem: `{mem}` is not a size such as 4G or 500M"
                    )
                })?;
                if mb > partition.memory_mb {
                    bail!(
                        "executor.resources.{kind}.mem: {mem}, but the largest node of partition \
                         `{}` has {} MB; ask for at most that",
                        partition.name,
                        partition.memory_mb
                    );
                }
            }
            if let Some(time) = &r.time {
                let s = cluster::time_s(time).with_context(|| {
                    format!(
                        "executor.resources.{kind}.time: `{time}` is not a time such as 2:00:00"
                    )
                })?;
                if let Some(limit) = partition.time_limit_s.filter(|&l| s > l) {
                    bail!(
                        "executor.resources.{kind}.time: {time}, but partition `{}` allows {}; ask \
                         for at most that",
                        partition.name,
                        sbatch_time(limit)
                    );
                }
            }
        }
        Ok(())
    }

    /// `mem` and `time` for a stage: the experiment's for its kind, else its `default`, else
    /// what the stage reserves, at most what the partition has (the experiment's own values
    /// are checked against it when the run starts: `Slurm::new`).
    pub fn resources_for(
        &self,
        kind: &str,
        reserved: Reservation,
        partition: Option<&Partition>,
    ) -> (String, String) {
        let reserved = match partition {
            Some(p) => Reservation {
                memory_mb: reserved.memory_mb.min(p.memory_mb),
                time_limit_s: reserved
                    .time_limit_s
                    .min(p.time_limit_s.unwrap_or(u64::MAX)),
            },
            None => reserved,
        };
        let pick = |f: fn(&Resources) -> &Option<String>, reserved: String| {
            [self.resources.get(kind), self.resources.get("default")]
                .into_iter()
                .flatten()
                .find_map(|r| f(r).clone())
                .unwrap_or(reserved)
        };
        (
            pick(|r| &r.mem, sbatch_memory(reserved.memory_mb)),
            pick(|r| &r.time, sbatch_time(reserved.time_limit_s)),
        )
    }
}

/// Megabytes as `sbatch --mem` reads them: `8G`, or `1500M`.
fn sbatch_memory(mb: u64) -> String {
    if mb.is_multiple_of(1024) {
        format!("{}G", mb / 1024)
    } else {
        format!("{mb}M")
    }
}

/// Seconds as `sbatch --time` reads them: `hours:minutes:seconds`.
fn sbatch_time(s: u64) -> String {
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// Where a job stands, from `squeue`'s state names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JobState {
    /// Not in `squeue`'s answer: right after submission (pending), or finished and forgotten.
    Unknown,
    Active(String),
    Completed,
    Failed(String),
    /// Gone from `squeue` after it listed the job, or never listed after the grace period:
    /// finished and purged, or lost by a controller that restarted; the store and the job's
    /// log tell which.
    Forgotten,
}

impl JobState {
    pub fn parse(state: &str) -> JobState {
        match state {
            "COMPLETED" => JobState::Completed,
            "PENDING" | "CONFIGURING" | "RUNNING" | "COMPLETING" | "SUSPENDED" | "REQUEUED"
            | "RESIZING" | "SIGNALING" | "STAGE_OUT" | "REQUEUE_HOLD" | "REQUEUE_FED"
            | "RESV_DEL_HOLD" | "STOPPED" => JobState::Active(state.to_string()),
            other => JobState::Failed(other.to_string()),
        }
    }
}

/// `squeue -o '%i|%T|%r'` lines as job ids, states and why a job waits (none for `None`);
/// other lines are ignored.
pub fn parse_squeue(text: &str) -> BTreeMap<JobId, (JobState, Option<String>)> {
    text.lines()
        .filter_map(|line| {
            let mut fields = line.trim().splitn(3, '|').map(str::trim);
            let id = fields.next().filter(|id| is_job_id(id))?.to_string();
            let state = JobState::parse(fields.next()?);
            let reason = fields
                .next()
                .filter(|r| !r.is_empty() && *r != "None")
                .map(str::to_string);
            Some((id, (state, reason)))
        })
        .collect()
}

/// A job's id as Slurm writes it: `123`, or `123_4` for an element of an array.
pub type JobId = String;

/// `123` or `123_4`.
fn is_job_id(text: &str) -> bool {
    let mut parts = text.splitn(2, '_');
    let digits =
        |p: Option<&str>| p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()));
    digits(parts.next()) && parts.next().is_none_or(|p| digits(Some(p)))
}

/// `sbatch --parsable`'s answer: `ID` or `ID;CLUSTER`.
pub fn parse_job_id(text: &str) -> Result<u64> {
    let first = text.trim().split(';').next().unwrap_or("");
    first
        .parse()
        .with_context(|| format!("sbatch answered `{}`, not a job id", text.trim()))
}

/// A word for `sh`, quoted only when it must be.
pub fn shell_word(word: &str) -> String {
    let plain = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if plain {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// A job name from the run and a task label, in characters every Slurm accepts.
pub fn job_name(run: &str, label: &str) -> String {
    let label: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.=[]".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{run}:{label}")
}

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

/// Whether a Slurm client's error says the controller is down or restarting, which passes.
pub fn controller_unreachable(error: &str) -> bool {
    [
        "Unable to contact slurm controller",
        "Socket timed out",
        "Zero Bytes were transmitted",
        "Connection refused",
        "slurm_receive_msg",
    ]
    .iter()
    .any(|m| error.contains(m))
}

/// A finished job's accounting, from `sacct`: what goes into its artifact's manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Accounting {
    pub job: String,
    pub state: String,
    pub exit_code: String,
    pub elapsed: String,
    /// The largest resident set of its steps (bytes); none where sacct gathered none.
    pub max_rss_bytes: Option<u64>,
}

/// `sacct --noheader --parsable2 --format=JobID,State,ExitCode,Elapsed,MaxRSS` for one job:
/// the job's own line and the peak memory over its steps' lines (`ID.batch`, `ID.extern`).
pub fn parse_sacct(text: &str, id: &str) -> Option<Accounting> {
    let mut job = None;
    let mut max_rss = None;
    for line in text.lines() {
        let fields: Vec<&str> = line.trim().split('|').collect();
        let [job_id, state, exit_code, elapsed, rss, ..] = fields[..] else {
            continue;
        };
        let step_of_job = job_id
            .strip_prefix(id)
            .is_some_and(|rest| rest.is_empty() || rest.starts_with('.'));
        if !step_of_job {
            continue;
        }
        if let Some(bytes) = parse_rss(rss) {
            max_rss = Some(max_rss.map_or(bytes, |m: u64| m.max(bytes)));
        }
        if job_id == id {
            job = Some(Accounting {
                job: id.to_string(),
                // `CANCELLED by 1000`: the state is the first word.
                state: state.split_whitespace().next().unwrap_or(state).to_string(),
                exit_code: exit_code.to_string(),
                elapsed: elapsed.to_string(),
                max_rss_bytes: None,
            });
        }
    }
    job.map(|j| Accounting {
        max_rss_bytes: max_rss,
        ..j
    })
}

/// sacct's `MaxRSS` (`10240K`, `1.50M`, `2G`, bytes without a suffix) in bytes.
fn parse_rss(text: &str) -> Option<u64> {
    let text = text.trim();
    let (number, unit) = match text.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&text[..i], c.to_ascii_uppercase()),
        _ => (text, 'B'),
    };
    let scale = match unit {
        'B' => 1.0,
        'K' => 1024.0,
        'M' => 1024.0 * 1024.0,
        'G' => 1024.0 * 1024.0 * 1024.0,
        'T' => 1024.0f64.powi(4),
        _ => return None,
    };
    Some((number.parse::<f64>().ok()? * scale).round() as u64)
}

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

/// Where a batched submission's job id (or why there is none) goes.
type Reply = std::sync::mpsc::Sender<Result<JobId, String>>;

/// A job's CPUs, `--mem` and `--time`: what instances of one array share.
type Size = (usize, String, String);

/// One task's job, before it is submitted.
struct Submission {
    label: String,
    kind: String,
    size: Size,
    /// Its command line, quoted for the shell.
    line: String,
    log: PathBuf,
}

/// How long the array submitter waits for more instances after the first becomes ready: the
/// scheduler hands over a wave's ready instances within milliseconds of each other.
const ARRAY_GATHER: Duration = Duration::from_millis(200);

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

    /// What a task's job asks for and runs.
    fn submission(&self, task: &Task, log: &Path) -> Submission {
        let partition = self.partition.as_ref();
        let cpus = self.spec.cpus_for(task.stage.threads(), partition);
        let (mem, time) =
            self.spec
                .resources_for(task.stage.kind(), task.stage.reservation(), partition);
        let line = (self.command)(&task.key, cpus)
            .iter()
            .map(|w| shell_word(w))
            .collect::<Vec<_>>()
            .join(" ");
        Submission {
            label: task.label().to_string(),
            kind: task.stage.kind().to_string(),
            size: (cpus, mem, time),
            line,
            log: log.to_path_buf(),
        }
    }

    /// Submits a task's job, in an array with others where `executor.arrays` says so.
    fn submit(&self, task: &Task, log: &Path) -> Result<JobId> {
        let submission = self.submission(task, log);
        if !self.spec.arrays {
            return self.submit_one(&submission);
        }
        let (reply, answer) = std::sync::mpsc::channel();
        self.batch.lock().unwrap().push((submission, reply));
        self.batched.notify_all();
        answer
            .recv()
            .context("the array submitter stopped")?
            .map_err(anyhow::Error::msg)
    }

    /// The options every job of this run gets.
    fn common_options(&self, (cpus, mem, time): &Size) -> Result<Vec<String>> {
        let mut options = vec![
            "--parsable".to_string(),
            format!("--cpus-per-task={cpus}"),
            format!("--mem={mem}"),
            format!("--time={time}"),
            "--export=ALL".to_string(),
            format!("--chdir={}", std::env::current_dir()?.display()),
        ];
        options.extend(
            self.spec
                .partition
                .iter()
                .map(|p| format!("--partition={p}")),
        );
        options.extend(self.spec.account.iter().map(|a| format!("--account={a}")));
        options.extend(self.spec.sbatch.iter().cloned());
        Ok(options)
    }

    fn submit_one(&self, s: &Submission) -> Result<JobId> {
        let mut options = self.common_options(&s.size)?;
        options.extend([
            format!("--job-name={}", job_name(&self.run, &s.label)),
            format!("--output={}", s.log.display()),
            format!("--wrap={}", s.line),
        ]);
        Ok(self.sbatch(&options, &s.label)?.to_string())
    }

    /// One job array for submissions of one size: element `i` runs line `i` of a file of
    /// command lines, its output in its own log as a single job's would be.
    fn submit_array(&self, batch: &[&Submission]) -> Result<Vec<JobId>> {
        let [first, ..] = batch else {
            return Ok(Vec::new());
        };
        let lines: String = batch
            .iter()
            .map(|s| {
                format!(
                    "exec > {} 2>&1; {}\n",
                    shell_word(&s.log.display().to_string()),
                    s.line
                )
            })
            .collect();
        let file = self.logs.join(format!(
            "array-{}.sh",
            blake3::hash(lines.as_bytes()).to_hex()
        ));
        std::fs::write(&file, &lines)
            .with_context(|| format!("cannot write {}", file.display()))?;
        let label = format!("{} x{}", first.kind, batch.len());
        let mut options = self.common_options(&first.size)?;
        options.extend([
            format!("--array=0-{}", batch.len() - 1),
            format!("--job-name={}", job_name(&self.run, &label)),
            format!("--output={}", self.logs.join("array-%A_%a.log").display()),
            format!(
                "--wrap=eval \"$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {})\"",
                shell_word(&file.display().to_string())
            ),
        ]);
        let base = self.sbatch(&options, &label)?;
        Ok((0..batch.len()).map(|i| format!("{base}_{i}")).collect())
    }

    /// Submits what waits in the batch, a job array per stage kind and size; every waiting
    /// task gets its job's id or the error.
    fn submit_batch(&self) {
        let waiting = std::mem::take(&mut *self.batch.lock().unwrap());
        // One array per stage kind and size: its name then says what its elements are.
        let mut groups: Vec<((&str, &Size), Vec<usize>)> = Vec::new();
        for (i, (s, _)) in waiting.iter().enumerate() {
            let of = (s.kind.as_str(), &s.size);
            match groups.iter_mut().find(|(group, _)| *group == of) {
                Some((_, members)) => members.push(i),
                None => groups.push((of, vec![i])),
            }
        }
        for (_, members) in groups {
            let batch: Vec<&Submission> = members.iter().map(|&i| &waiting[i].0).collect();
            let ids = match batch.as_slice() {
                [one] => self.submit_one(one).map(|id| vec![id]),
                _ => self.submit_array(&batch),
            };
            for (k, &i) in members.iter().enumerate() {
                let answer = match &ids {
                    Ok(ids) => Ok(ids[k].clone()),
                    Err(e) => Err(format!("{e:#}")),
                };
                let _ = waiting[i].1.send(answer);
            }
        }
    }

    /// `sbatch OPTIONS`, again while the controller does not answer; the job's id.
    fn sbatch(&self, options: &[String], label: &str) -> Result<u64> {
        let mut pause = Duration::from_secs(1);
        loop {
            let clock = Instant::now();
            let out = Command::new("sbatch")
                .args(options)
                .output()
                .context("cannot run sbatch (is Slurm's client on PATH?)")?;
            let took = clock.elapsed().as_secs_f64();
            self.costs.lock().unwrap().sbatch.push(took);
            if out.status.success() {
                return parse_job_id(&String::from_utf8_lossy(&out.stdout));
            }
            let error = String::from_utf8_lossy(&out.stderr).trim().to_string();
            if !controller_unreachable(&error) || pause > CONTROLLER_PATIENCE {
                bail!("sbatch refused the job: {error}");
            }
            eprintln!(
                "slurm: {label}: the controller does not answer ({error}); submitting again in {} s",
                pause.as_secs()
            );
            std::thread::sleep(pause);
            pause *= 2;
        }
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
    fn squeue_lines_become_states_and_other_lines_are_ignored() {
        let states = parse_squeue(
            "12|RUNNING|None\n13|COMPLETED|None\n  14|PENDING |PartitionConfig\n15|FAILED|\n\
             16|TIMEOUT|None\n17_3|PENDING|BeginTime\n18_|RUNNING|None\nnoise\n",
        );
        assert_eq!(states["12"], (JobState::Active("RUNNING".into()), None));
        assert_eq!(states["13"].0, JobState::Completed);
        assert_eq!(
            states["14"],
            (
                JobState::Active("PENDING".into()),
                Some("PartitionConfig".into())
            )
        );
        assert_eq!(states["15"], (JobState::Failed("FAILED".into()), None));
        assert_eq!(states["16"].0, JobState::Failed("TIMEOUT".into()));
        // An array's element, as `squeue --array` lists it.
        assert_eq!(states["17_3"].1.as_deref(), Some("BeginTime"));
        assert_eq!(states.len(), 6);
    }

    #[test]
    fn a_forgotten_job_without_a_log_is_lost_and_a_down_controller_passes() {
        let dir = std::env::temp_dir().join(format!("orchestrate-lost-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("job.log");
        assert!(lost_before_start(&JobState::Forgotten, &log));
        assert!(!lost_before_start(&JobState::Completed, &log));
        std::fs::write(&log, "started").unwrap();
        assert!(!lost_before_start(&JobState::Forgotten, &log), "it started");
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(controller_unreachable(
            "sbatch: error: Batch job submission failed: Unable to contact slurm controller \
             (connect failure)"
        ));
        assert!(!controller_unreachable(
            "sbatch: error: Batch job submission failed: Invalid account or account/partition"
        ));
    }

    #[test]
    fn sacct_lines_become_the_jobs_accounting_with_its_steps_peak_memory() {
        let text = "41|COMPLETED|0:0|00:01:05|\n\
                    41.batch|COMPLETED|0:0|00:01:05|1.50M\n\
                    41.extern|COMPLETED|0:0|00:01:05|10240K\n\
                    412|FAILED|1:0|00:00:01|\n";
        assert_eq!(
            parse_sacct(text, "41"),
            Some(Accounting {
                job: "41".into(),
                state: "COMPLETED".into(),
                exit_code: "0:0".into(),
                elapsed: "00:01:05".into(),
                max_rss_bytes: Some(10_485_760),
            })
        );
        assert_eq!(parse_sacct(text, "412").unwrap().state, "FAILED");
        let cancelled = parse_sacct("7|CANCELLED by 1000|0:15|00:00:03|\n", "7").unwrap();
        assert_eq!(
            (cancelled.state.as_str(), cancelled.max_rss_bytes),
            ("CANCELLED", None)
        );
        assert_eq!(parse_sacct(text, "5"), None);
        assert_eq!(parse_rss("2G"), Some(2 << 30));
        assert_eq!(parse_rss("512"), Some(512));
        assert_eq!(parse_rss(""), None);
    }

    #[test]
    fn sbatch_answers_with_an_id_and_maybe_a_cluster() {
        assert_eq!(parse_job_id("42\n").unwrap(), 42);
        assert_eq!(parse_job_id("42;local").unwrap(), 42);
        assert!(parse_job_id("sbatch: error").is_err());
    }

    #[test]
    fn words_are_quoted_only_when_the_shell_would_split_or_expand_them() {
        assert_eq!(shell_word("/a/b-c.yaml"), "/a/b-c.yaml");
        assert_eq!(shell_word("render.frames=2"), "render.frames=2");
        assert_eq!(shell_word("sweep={grid: [1, 2]}"), "'sweep={grid: [1, 2]}'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
    }

    #[test]
    fn a_job_name_carries_the_run_and_the_label() {
        assert_eq!(
            job_name("orchestrate-7", "peg[angle_deg=10]/sample.pick"),
            "orchestrate-7:peg[angle_deg=10]_sample.pick"
        );
    }

    #[test]
    fn resources_come_from_the_kind_then_the_default_then_the_stage() {
        let mut spec = SlurmSpec::default();
        let learning = Reservation {
            memory_mb: 8192,
            time_limit_s: 24 * 3600,
        };
        let small = Reservation {
            memory_mb: 1500,
            time_limit_s: 90,
        };
        assert_eq!(
            spec.resources_for("finetune", learning, None),
            ("8G".into(), "24:00:00".into())
        );
        assert_eq!(
            spec.resources_for("sample", small, None),
            ("1500M".into(), "0:01:30".into())
        );
        // What a stage reserves is capped to the partition; the experiment's own values were
        // checked against it.
        let node = Partition {
            name: "debug".into(),
            cpus: 2,
            memory_mb: 7900,
            time_limit_s: Some(4 * 3600),
        };
        assert_eq!(
            spec.resources_for("finetune", learning, Some(&node)),
            ("7900M".into(), "4:00:00".into())
        );
        assert_eq!(spec.cpus_for(ALL_THREADS, Some(&node)), 2);
        assert_eq!(spec.cpus_for(1, Some(&node)), 1);
        spec.resources.insert(
            "default".into(),
            Resources {
                mem: Some("1G".into()),
                time: None,
            },
        );
        spec.resources.insert(
            "finetune".into(),
            Resources {
                mem: None,
                time: Some("4:00:00".into()),
            },
        );
        assert_eq!(
            spec.resources_for("finetune", learning, None),
            ("1G".into(), "4:00:00".into())
        );
        assert_eq!(
            spec.resources_for("sample", Reservation::default(), None),
            ("1G".into(), "1:00:00".into())
        );
        assert_eq!(spec.cpus_for(ALL_THREADS, None), 4);
        assert_eq!(spec.cpus_for(1, None), 1);
        assert_eq!(spec.cpus_for(16, None), 4);
        assert!(spec.check_against(&node).is_ok());
        spec.resources.get_mut("finetune").unwrap().time = Some("1-00:00:00".into());
        let err = spec.check_against(&node).unwrap_err().to_string();
        assert!(
            err.starts_with(
                "executor.resources.finetune.time: 1-00:00:00, but partition `debug` allows 4:00:00"
            ),
            "{err}"
        );
        spec.resources.get_mut("default").unwrap().mem = Some("64G".into());
        let err = spec.check_against(&node).unwrap_err().to_string();
        assert!(
            err.contains("largest node of partition `debug` has 7900 MB"),
            "{err}"
        );
    }
}
