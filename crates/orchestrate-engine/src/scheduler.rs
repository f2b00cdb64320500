//! The scheduler: runs the tasks the rebuilder says are out of date, in dependency order,
//! independent ones in parallel within a budget of `jobs` threads. Each task is granted the
//! threads its stage declares, at most the budget, and starts only when its grant fits; among
//! the ready tasks the one with the longest expected path to the end of the DAG (its critical
//! path, `critical`) starts first, and smaller ones fill the threads left. A stage that declares
//! more than one thread runs on a rayon pool of its grant, so its parallel work stays inside.
//!
//! Fail fast by default: after a failure nothing new starts, running tasks finish. With
//! `keep_going`, only what depends on the failure is skipped.

use std::collections::{BinaryHeap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use petgraph::Direction;
use petgraph::graph::NodeIndex;

pub use super::events::{Observer, Outcome, Quiet};

use super::critical;
use super::dag::Dag;
use super::store::Store;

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
/// (the Slurm executor, `orchestrate::slurm::Slurm`).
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
        super::build::build_one(dag, store, i, threads, observer)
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
