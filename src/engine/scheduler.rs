//! The scheduler: runs the tasks the rebuilder says are out of date, in dependency order,
//! independent ones in parallel within a budget of `jobs` threads. Each task is granted the
//! threads its stage declares, at most the budget, and starts only when its grant fits; among
//! the ready tasks the one with the longest expected path to the end of the DAG (its critical
//! path, `critical`) starts first, and smaller ones fill the threads left. A stage that declares
//! more than one thread runs on a rayon pool of its grant, so its parallel work stays inside.
//!
//! Fail fast by default: after a failure nothing new starts, running tasks finish. With
//! `keep_going`, only what depends on the failure is skipped.

use std::collections::{BTreeMap, BinaryHeap, VecDeque};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use std::time::{Instant, SystemTime};

use anyhow::{Context as _, Result, anyhow};
use petgraph::Direction;
use petgraph::graph::NodeIndex;
use serde::Serialize;

use super::critical;
use super::dag::{Dag, InputFrom, Task};
use super::stage::{Context, ProgressSink};
use super::store::{LOG, Store};
use super::trace::{InputTrace, Manifest, hostname};

#[derive(Clone, Debug)]
pub struct Options {
    /// The thread budget.
    pub jobs: usize,
    pub keep_going: bool,
    pub order: Order,
}

/// Which ready task starts next.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Order {
    /// The longest expected path to the end first, within the thread budget.
    #[default]
    CriticalPath,
    /// First come, first served, `jobs` tasks at a time whatever threads they use: the
    /// baseline the thread budget and the critical path are measured against.
    Fifo,
    /// One task at a time with its grant: each stage's standalone time, for measuring.
    Serial,
}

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

/// What a run ends with: every task's outcome, by node index.
pub struct Outcomes {
    pub outcomes: Vec<Outcome>,
}

impl Outcomes {
    pub fn count(&self, pred: impl Fn(&Outcome) -> bool) -> usize {
        self.outcomes.iter().filter(|o| pred(o)).count()
    }
    pub fn built(&self) -> usize {
        self.count(|o| matches!(o, Outcome::Built { .. }))
    }
    pub fn cached(&self) -> usize {
        self.count(|o| matches!(o, Outcome::Cached | Outcome::BuiltElsewhere))
    }
    pub fn failed(&self) -> usize {
        self.count(|o| matches!(o, Outcome::Failed { .. }))
    }
    pub fn skipped(&self) -> usize {
        self.count(|o| matches!(o, Outcome::Skipped { .. }))
    }
    pub fn ok(&self) -> bool {
        !self.outcomes.iter().any(Outcome::is_failure)
    }
}

/// Where a task's stage runs: in this process ([`Local`]), or elsewhere
/// ([`super::slurm::Slurm`]).
pub trait Executor: Sync {
    /// The share of the thread budget a task whose stage declares `threads` takes.
    fn grant(&self, threads: usize, budget: usize) -> usize;
    /// Builds task `i` into the store, its inputs being there.
    fn execute(
        &self,
        dag: &Dag,
        store: &Store,
        i: NodeIndex,
        threads: usize,
        observer: &dyn Observer,
    ) -> Outcome;
    /// A failure stopped the run (fail-fast): end what runs elsewhere.
    fn stop(&self) {}
}

/// Stages run in this process, on the scheduler's worker threads.
pub struct Local;

impl Executor for Local {
    fn grant(&self, threads: usize, budget: usize) -> usize {
        threads.clamp(1, budget)
    }
    fn execute(
        &self,
        dag: &Dag,
        store: &Store,
        i: NodeIndex,
        threads: usize,
        observer: &dyn Observer,
    ) -> Outcome {
        execute(dag, store, i, threads, observer)
    }
}

pub fn run(dag: &Dag, store: &Store, opts: &Options, observer: &dyn Observer) -> Outcomes {
    run_on(dag, store, opts, observer, &Local)
}

/// [`run`] with the stages run by `executor`.
pub fn run_on(
    dag: &Dag,
    store: &Store,
    opts: &Options,
    observer: &dyn Observer,
    executor: &dyn Executor,
) -> Outcomes {
    let n = dag.len();
    let mut outcomes: Vec<Option<Outcome>> = (0..n)
        .map(|i| {
            store
                .contains(&dag.task(NodeIndex::new(i)).key)
                .then_some(Outcome::Cached)
        })
        .collect();
    for (i, o) in outcomes.iter().enumerate() {
        let task = dag.task(NodeIndex::new(i));
        if o.is_some() {
            if let Err(e) = store.note_cached(&task.labels, &task.key) {
                // A trace is a pointer for `show` and the estimates; the artifact stands.
                eprintln!(
                    "warning: cannot point {} at its cached artifact: {e:#}",
                    task.labels.join(", ")
                );
            }
        }
    }
    let mut pending: Vec<usize> = (0..n)
        .map(|i| {
            dag.graph
                .neighbors_directed(NodeIndex::new(i), Direction::Incoming)
                .filter(|j| outcomes[j.index()].is_none())
                .count()
        })
        .collect();
    let to_run = outcomes.iter().filter(|o| o.is_none()).count();
    if to_run == 0 {
        observer.begin(0, n, 0.0);
        return Outcomes {
            outcomes: outcomes.into_iter().map(Option::unwrap).collect(),
        };
    }
    let budget = opts.jobs.max(1);
    let runs: Vec<bool> = outcomes.iter().map(Option::is_none).collect();
    let durations = critical::durations(dag, store, &runs);
    let levels = critical::bottom_levels(dag, &durations, &runs);
    let expected = critical::expected(dag, &durations, &runs, budget);
    observer.begin(to_run, n - to_run, expected.wall_seconds);

    let grant = |i: NodeIndex| executor.grant(dag.task(i).stage.threads(), budget);
    // Read by running tasks too: one that fails stops the run before the main thread hears.
    let stopped = AtomicBool::new(false);
    // At most `budget` tasks run at once (each is granted a thread or more), so that many
    // workers, started once: a thread per task would cost more than the engine's own work.
    let workers = budget.min(to_run);
    std::thread::scope(|scope| {
        let (job_tx, job_rx) = mpsc::channel::<(NodeIndex, usize)>();
        let job_rx = Arc::new(Mutex::new(job_rx));
        let (done_tx, done_rx) = mpsc::channel::<(NodeIndex, usize, Outcome)>();
        for _ in 0..workers {
            let (job_rx, done_tx, stopped) = (Arc::clone(&job_rx), done_tx.clone(), &stopped);
            scope.spawn(move || {
                loop {
                    let next = job_rx.lock().unwrap().recv();
                    let Ok((i, threads)) = next else { break };
                    let outcome = if stopped.load(Ordering::SeqCst) {
                        stopped_outcome()
                    } else {
                        executor.execute(dag, store, i, threads, observer)
                    };
                    if outcome.is_failure()
                        && !opts.keep_going
                        && !stopped.swap(true, Ordering::SeqCst)
                    {
                        executor.stop();
                    }
                    if done_tx.send((i, threads, outcome)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(done_tx);
        let mut ready = Ready::new(opts.order, &levels);
        for i in (0..n).filter(|&i| outcomes[i].is_none() && pending[i] == 0) {
            ready.push(NodeIndex::new(i));
        }
        let (mut running, mut used) = (0usize, 0usize);
        loop {
            if !stopped.load(Ordering::SeqCst) {
                let slots = match opts.order {
                    Order::Serial => 1,
                    Order::Fifo | Order::CriticalPath => budget,
                };
                // Fifo counts tasks, the critical path order threads.
                let budgeted = opts.order == Order::CriticalPath;
                for (i, threads) in ready.take(
                    |threads| {
                        if budgeted {
                            (used + threads <= budget)
                                .then(|| used += threads)
                                .is_some()
                        } else {
                            (running < slots).then(|| running += 1).is_some()
                        }
                    },
                    grant,
                ) {
                    if budgeted {
                        running += 1;
                    }
                    job_tx.send((i, threads)).expect("workers are alive");
                }
            }
            if running == 0 {
                break;
            }
            let (i, threads, outcome) = done_rx.recv().expect("a started task always reports");
            running -= 1;
            if opts.order == Order::CriticalPath {
                used -= threads;
            }
            observer.finished(dag.task(i), &outcome);
            let failed = outcome.is_failure();
            outcomes[i.index()] = Some(outcome);
            if failed {
                if opts.keep_going {
                    skip_dependents(dag, i, &mut outcomes, observer);
                } else if !stopped.swap(true, Ordering::SeqCst) {
                    executor.stop();
                }
                continue;
            }
            for next in dag.graph.neighbors_directed(i, Direction::Outgoing) {
                let j = next.index();
                pending[j] -= 1;
                if pending[j] == 0 && outcomes[j].is_none() {
                    ready.push(next);
                }
            }
        }
        drop(job_tx);
    });

    let outcomes = outcomes
        .into_iter()
        .map(|o| o.unwrap_or_else(stopped_outcome))
        .collect();
    Outcomes { outcomes }
}

/// The ready tasks: in arrival order (fifo, serial), or highest bottom level first, ties by
/// index (the critical path).
struct Ready<'a> {
    order: Order,
    levels: &'a [f64],
    fifo: VecDeque<NodeIndex>,
    heap: BinaryHeap<ByLevel>,
}

/// A ready task ordered by its bottom level, then the lower index first.
#[derive(PartialEq)]
struct ByLevel(f64, NodeIndex);

impl Eq for ByLevel {}

impl Ord for ByLevel {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0).then(other.1.cmp(&self.1))
    }
}

impl PartialOrd for ByLevel {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl<'a> Ready<'a> {
    fn new(order: Order, levels: &'a [f64]) -> Self {
        Ready {
            order,
            levels,
            fifo: VecDeque::new(),
            heap: BinaryHeap::new(),
        }
    }

    fn push(&mut self, i: NodeIndex) {
        match self.order {
            Order::CriticalPath => self.heap.push(ByLevel(self.levels[i.index()], i)),
            Order::Fifo | Order::Serial => self.fifo.push_back(i),
        }
    }

    /// The tasks to start now with their grants, in order, each while `admit(grant)` says it
    /// fits. First come, first served stops at the first that does not; the critical path
    /// order lets the smaller ones behind it fill the threads left.
    fn take(
        &mut self,
        mut admit: impl FnMut(usize) -> bool,
        grant: impl Fn(NodeIndex) -> usize,
    ) -> Vec<(NodeIndex, usize)> {
        let mut started = Vec::new();
        match self.order {
            Order::Fifo | Order::Serial => {
                while let Some(&i) = self.fifo.front() {
                    if !admit(grant(i)) {
                        break;
                    }
                    self.fifo.pop_front();
                    started.push((i, grant(i)));
                }
            }
            Order::CriticalPath => {
                let mut waiting = Vec::new();
                while let Some(top) = self.heap.pop() {
                    let threads = grant(top.1);
                    if admit(threads) {
                        started.push((top.1, threads));
                    } else {
                        waiting.push(top);
                        // Not even one thread is left: nothing behind it fits either.
                        if threads == 1 {
                            break;
                        }
                    }
                }
                self.heap.extend(waiting);
            }
        }
        started
    }
}

fn stopped_outcome() -> Outcome {
    Outcome::Skipped {
        because: "the run stopped after a failure (use --keep-going to go on)".into(),
    }
}

fn skip_dependents(
    dag: &Dag,
    failed: NodeIndex,
    outcomes: &mut [Option<Outcome>],
    observer: &dyn Observer,
) {
    let mut stack = vec![failed];
    while let Some(i) = stack.pop() {
        for next in dag.graph.neighbors_directed(i, Direction::Outgoing) {
            if outcomes[next.index()].is_none() {
                let outcome = Outcome::Skipped {
                    because: format!("its input {} failed", dag.task(failed).label()),
                };
                observer.finished(dag.task(next), &outcome);
                outcomes[next.index()] = Some(outcome);
                stack.push(next);
            }
        }
    }
}

struct TaskProgress<'a> {
    task: &'a Task,
    observer: &'a dyn Observer,
}

impl ProgressSink for TaskProgress<'_> {
    fn progress(&self, done: u64, total: u64) {
        self.observer.progress(self.task, done, total);
    }
    fn status(&self, text: &str) {
        self.observer.status(self.task, text);
    }
}

/// Builds task `i` alone on `threads` threads when its inputs are in the store: what
/// `orchestrate report` does for a report that is not built yet, and a Slurm job.
pub fn build_one(
    dag: &Dag,
    store: &Store,
    i: NodeIndex,
    threads: usize,
    observer: &dyn Observer,
) -> Outcome {
    execute(dag, store, i, threads, observer)
}

/// An observer that drops what it is told: a run's events or a stage's progress, where no
/// person watches (a Slurm job, a partial report, tests).
pub struct Quiet;

impl Observer for Quiet {}

impl ProgressSink for Quiet {
    fn progress(&self, _: u64, _: u64) {}
    fn status(&self, _: &str) {}
}

/// Runs task `i`'s stage with only those of its inputs that are in the store, writing into
/// `out_dir` and never into the store (its key covers inputs it did not read): a partial
/// report of a sweep not fully built. Only stages that take missing inputs
/// ([`super::Stage::partial`]) may be run so. Returns the roles that were missing.
pub fn run_partial(dag: &Dag, store: &Store, i: NodeIndex, out_dir: &Path) -> Result<Vec<String>> {
    let task = dag.task(i);
    anyhow::ensure!(
        task.stage.partial(),
        "{} cannot run without all its inputs",
        task.label()
    );
    let mut inputs = BTreeMap::new();
    let mut missing = Vec::new();
    for input in &task.inputs {
        match &input.from {
            InputFrom::Task(g) if store.contains(&dag.task(*g).key) => {
                inputs.insert(
                    input.role.clone(),
                    (store.out_dir(&dag.task(*g).key), input.key),
                );
            }
            InputFrom::Task(_) => missing.push(input.role.clone()),
            InputFrom::File(p) => {
                inputs.insert(input.role.clone(), (p.clone(), input.key));
            }
        }
    }
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let log = out_dir.join(LOG);
    let mut ctx = Context::new(
        task.key,
        inputs,
        out_dir.to_path_buf(),
        store.root(),
        &log,
        &Quiet,
        1,
    )?;
    task.stage.run(&mut ctx)?;
    drop(ctx);
    let _ = std::fs::remove_file(&log);
    Ok(missing)
}

fn execute(
    dag: &Dag,
    store: &Store,
    i: NodeIndex,
    threads: usize,
    observer: &dyn Observer,
) -> Outcome {
    let task = dag.task(i);
    observer.started(task);
    match build(dag, store, task, threads, observer) {
        Ok(outcome) => outcome,
        Err(e) => Outcome::Failed {
            error: format!("{e:#}"),
            log: None,
        },
    }
}

fn build(
    dag: &Dag,
    store: &Store,
    task: &Task,
    threads: usize,
    observer: &dyn Observer,
) -> Result<Outcome> {
    let lock = store.lock(&task.key)?;
    if store.contains(&task.key) {
        return Ok(Outcome::BuiltElsewhere);
    }
    let staging = store.begin(&task.key, &lock)?;
    let mut inputs = BTreeMap::new();
    let mut input_traces = Vec::new();
    for input in &task.inputs {
        let (path, from) = match &input.from {
            InputFrom::Task(g) => {
                let source = dag.task(*g);
                (
                    store.out_dir(&source.key),
                    format!("task {}", source.label()),
                )
            }
            InputFrom::File(p) => (p.clone(), format!("file {}", p.display())),
        };
        inputs.insert(input.role.clone(), (path, input.key));
        input_traces.push(InputTrace {
            role: input.role.clone(),
            key: input.key,
            from,
        });
    }
    let sink = TaskProgress { task, observer };
    let log_path = staging.log_path();
    let mut ctx = Context::new(
        task.key,
        inputs,
        staging.out_dir(),
        store.root(),
        &log_path,
        &sink,
        threads,
    )?;
    ctx.log(format!(
        "{} v{} for {} (key {}), {threads} thread{}",
        task.stage.kind(),
        task.stage.version(),
        task.labels.join(", "),
        task.key,
        if threads == 1 { "" } else { "s" }
    ));
    let started = SystemTime::now();
    let clock = Instant::now();
    let run = |ctx: &mut Context| {
        catch_unwind(AssertUnwindSafe(|| task.stage.run(ctx)))
            .unwrap_or_else(|panic| Err(anyhow!("the stage panicked: {}", panic_message(&panic))))
    };
    let (result, own_cpu) = if task.stage.threads() > 1 {
        // A pool per run, of its grant: the stage's rayon work cannot spill past its threads,
        // and the pool's threads are the stage's alone, so their CPU clocks are its CPU time.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("stage-{i}"))
            .build()
            .context("cannot start the stage's threads")?;
        let result = pool.install(|| run(&mut ctx));
        let cpu: f64 = pool.broadcast(|_| thread_cpu_seconds()).into_iter().sum();
        (result, cpu)
    } else {
        let before = thread_cpu_seconds();
        let result = run(&mut ctx);
        (result, thread_cpu_seconds() - before)
    };
    let result = result.and_then(|()| check_outputs(task, &staging.out_dir()));
    let seconds = clock.elapsed().as_secs_f64();
    let cpu_seconds = own_cpu + ctx.child_cpu_seconds();
    if let Err(e) = result {
        ctx.log(format!("failed after {seconds:.3} s: {e:#}"));
        let error = format!("{e:#}");
        store.record_failure(&task.labels, &task.key, &error, &log_path)?;
        return Ok(Outcome::Failed {
            error,
            log: Some(log_path),
        });
    }
    ctx.log(format!(
        "finished in {seconds:.3} s, {cpu_seconds:.3} CPU seconds"
    ));
    let measured = ctx.take_measured();
    drop(ctx);
    let manifest = Manifest {
        key: task.key,
        stage: task.stage.kind().to_string(),
        version: task.stage.version(),
        params: task.params.clone(),
        inputs: input_traces,
        labels: task.labels.clone(),
        outputs: task.stage.outputs(),
        tool_version: env!("CARGO_PKG_VERSION").to_string(),
        started: humantime::format_rfc3339_millis(started).to_string(),
        finished: humantime::format_rfc3339_millis(SystemTime::now()).to_string(),
        seconds,
        threads: Some(threads),
        cpu_seconds: Some(cpu_seconds),
        host: hostname(),
        log: LOG.to_string(),
        measured,
        executor: None,
    };
    store
        .commit(staging, &manifest, &lock)
        .with_context(|| format!("cannot store the result of {}", task.label()))?;
    Ok(Outcome::Built { seconds })
}

/// The CPU time (user and system) the calling thread has used.
fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec for the call to fill; the clock id is a constant.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

fn check_outputs(task: &Task, out_dir: &std::path::Path) -> Result<()> {
    let missing: Vec<String> = task
        .stage
        .outputs()
        .into_iter()
        .filter(|o| !out_dir.join(o).exists())
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(anyhow!(
            "the stage finished without writing its declared output(s): {}",
            missing.join(", ")
        ))
    }
}

fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}
