//! Building one task into the store: under its key's lock, in a staging folder, the stage run
//! on a pool of its granted threads (a panic caught as its failure), its declared outputs
//! checked, and the manifest (its inputs, seconds and CPU seconds) committed last; or a stage
//! that reads what is built run outside the store (`run_partial`).

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::time::{Instant, SystemTime};

use anyhow::{Context as _, Result, anyhow};
use petgraph::graph::NodeIndex;

use super::dag::{Dag, InputFrom, Task};
use super::events::{Observer, Outcome, Quiet};
use super::stage::{Context, ProgressSink};
use super::store::{LOG, Store};
use super::trace::{InputTrace, Manifest, hostname};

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

/// Builds task `i` on `threads` threads, its inputs in the store: what each of a run's tasks
/// does, what `orchestrate report` does for a report that is not built yet, and a Slurm job.
pub fn build_one(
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
