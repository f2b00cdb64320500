//! The scheduler: runs the tasks the rebuilder says are out of date, in dependency order,
//! independent ones in parallel on `jobs` worker threads (a stage may use rayon inside).
//!
//! Fail fast by default: after a failure nothing new starts, running tasks finish. With
//! `keep_going`, only what depends on the failure is skipped.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime};

use anyhow::{Context as _, Result, anyhow};
use petgraph::Direction;
use petgraph::graph::NodeIndex;
use serde::Serialize;

use super::dag::{Dag, InputFrom, Task};
use super::stage::{Context, ProgressSink};
use super::store::{LOG, Store};
use super::trace::{InputTrace, Manifest, hostname};

#[derive(Clone, Debug)]
pub struct Options {
    pub jobs: usize,
    pub keep_going: bool,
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
pub trait Reporter: Sync {
    fn begin(&self, _to_run: usize, _cached: usize) {}
    fn started(&self, _task: &Task) {}
    fn progress(&self, _task: &Task, _done: u64, _total: u64) {}
    fn status(&self, _task: &Task, _text: &str) {}
    fn finished(&self, _task: &Task, _outcome: &Outcome) {}
}

pub struct Report {
    pub outcomes: Vec<Outcome>,
}

impl Report {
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

pub fn run(dag: &Dag, store: &Store, opts: &Options, reporter: &dyn Reporter) -> Report {
    let n = dag.len();
    let mut outcomes: Vec<Option<Outcome>> = (0..n)
        .map(|i| {
            store
                .contains(&dag.task(NodeIndex::new(i)).key)
                .then_some(Outcome::Cached)
        })
        .collect();
    let mut pending: Vec<usize> = (0..n)
        .map(|i| {
            dag.graph
                .neighbors_directed(NodeIndex::new(i), Direction::Incoming)
                .filter(|j| outcomes[j.index()].is_none())
                .count()
        })
        .collect();
    let to_run = outcomes.iter().filter(|o| o.is_none()).count();
    reporter.begin(to_run, n - to_run);
    if to_run == 0 {
        return Report {
            outcomes: outcomes.into_iter().map(Option::unwrap).collect(),
        };
    }

    let jobs = opts.jobs.max(1).min(to_run);
    // Read by workers too: jobs already queued when a failure stops the run must not start.
    let stopped = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let (job_tx, job_rx) = mpsc::channel::<NodeIndex>();
        let job_rx = Arc::new(Mutex::new(job_rx));
        let (done_tx, done_rx) = mpsc::channel::<(NodeIndex, Outcome)>();
        for _ in 0..jobs {
            let job_rx = Arc::clone(&job_rx);
            let done_tx = done_tx.clone();
            let stopped = &stopped;
            scope.spawn(move || {
                loop {
                    let next = job_rx.lock().unwrap().recv();
                    let Ok(i) = next else { break };
                    let outcome = if stopped.load(Ordering::SeqCst) {
                        stopped_outcome()
                    } else {
                        execute(dag, store, i, reporter)
                    };
                    // Set here, not when the main thread reads the result: this worker's next
                    // job must already see it.
                    if outcome.is_failure() && !opts.keep_going {
                        stopped.store(true, Ordering::SeqCst);
                    }
                    if done_tx.send((i, outcome)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(done_tx);

        let mut running = 0usize;
        for i in 0..n {
            if outcomes[i].is_none() && pending[i] == 0 {
                job_tx.send(NodeIndex::new(i)).expect("workers are alive");
                running += 1;
            }
        }
        while running > 0 {
            let (i, outcome) = done_rx.recv().expect("a worker reports every job it takes");
            running -= 1;
            reporter.finished(dag.task(i), &outcome);
            let failed = outcome.is_failure();
            outcomes[i.index()] = Some(outcome);
            if failed {
                if opts.keep_going {
                    skip_dependents(dag, i, &mut outcomes, reporter);
                } else {
                    stopped.store(true, Ordering::SeqCst);
                }
                continue;
            }
            for next in dag.graph.neighbors_directed(i, Direction::Outgoing) {
                let j = next.index();
                pending[j] -= 1;
                if pending[j] == 0 && outcomes[j].is_none() && !stopped.load(Ordering::SeqCst) {
                    job_tx.send(next).expect("workers are alive");
                    running += 1;
                }
            }
        }
        drop(job_tx);
    });

    let outcomes = outcomes
        .into_iter()
        .map(|o| o.unwrap_or_else(stopped_outcome))
        .collect();
    Report { outcomes }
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
    reporter: &dyn Reporter,
) {
    let mut stack = vec![failed];
    while let Some(i) = stack.pop() {
        for next in dag.graph.neighbors_directed(i, Direction::Outgoing) {
            if outcomes[next.index()].is_none() {
                let outcome = Outcome::Skipped {
                    because: format!("its input {} failed", dag.task(failed).label()),
                };
                reporter.finished(dag.task(next), &outcome);
                outcomes[next.index()] = Some(outcome);
                stack.push(next);
            }
        }
    }
}

struct TaskProgress<'a> {
    task: &'a Task,
    reporter: &'a dyn Reporter,
}

impl ProgressSink for TaskProgress<'_> {
    fn progress(&self, done: u64, total: u64) {
        self.reporter.progress(self.task, done, total);
    }
    fn status(&self, text: &str) {
        self.reporter.status(self.task, text);
    }
}

fn execute(dag: &Dag, store: &Store, i: NodeIndex, reporter: &dyn Reporter) -> Outcome {
    let task = dag.task(i);
    reporter.started(task);
    match build(dag, store, task, reporter) {
        Ok(outcome) => outcome,
        Err(e) => Outcome::Failed {
            error: format!("{e:#}"),
            log: None,
        },
    }
}

fn build(dag: &Dag, store: &Store, task: &Task, reporter: &dyn Reporter) -> Result<Outcome> {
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
    let sink = TaskProgress { task, reporter };
    let log_path = staging.log_path();
    let mut ctx = Context::new(task.key, inputs, staging.out_dir(), &log_path, &sink)?;
    ctx.log(format!(
        "{} v{} for {} (key {})",
        task.stage.kind(),
        task.stage.version(),
        task.labels.join(", "),
        task.key
    ));
    let started = SystemTime::now();
    let clock = Instant::now();
    let result = catch_unwind(AssertUnwindSafe(|| task.stage.run(&mut ctx)))
        .unwrap_or_else(|panic| Err(anyhow!("the stage panicked: {}", panic_message(&panic))))
        .and_then(|()| check_outputs(task, &staging.out_dir()));
    let seconds = clock.elapsed().as_secs_f64();
    if let Err(e) = result {
        ctx.log(format!("failed after {seconds:.3} s: {e:#}"));
        return Ok(Outcome::Failed {
            error: format!("{e:#}"),
            log: Some(log_path),
        });
    }
    ctx.log(format!("finished in {seconds:.3} s"));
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
        host: hostname(),
        log: LOG.to_string(),
    };
    store
        .commit(staging, &manifest, &lock)
        .with_context(|| format!("cannot store the result of {}", task.label()))?;
    Ok(Outcome::Built { seconds })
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
