//! `run FILE [TARGET...]`: every stage of the experiment that is not cached, in this process or
//! as Slurm jobs; then its reports published.

use std::path::Path;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

use anyhow::{Context as _, Result};
use serde_json::json;

use super::{ExecutorKind, Global, Schedule, cores, print_json, progress, publish};
use crate::engine::trace::{RunTask, RunTrace};
use crate::engine::{self, Dag, Pipeline};
use crate::slurm::{Slurm, SlurmSpec};

/// What `run` was asked for, besides the file.
pub(super) struct RunArgs<'a> {
    pub targets: &'a [String],
    pub jobs: Option<usize>,
    pub keep_going: bool,
    pub schedule: Schedule,
    pub json: bool,
    pub executor: ExecutorKind,
}

pub(super) fn run<P: Pipeline>(
    pipeline: &P,
    global: &Global,
    file: &Path,
    args: RunArgs<'_>,
) -> Result<ExitCode> {
    let (store, loaded) = global.open(pipeline, file, args.targets)?;
    let dag = loaded.dag;
    let observer = progress::for_terminal(args.json);
    let mut opts = engine::Options {
        jobs: args.jobs.unwrap_or_else(cores),
        keep_going: args.keep_going,
        order: args.schedule.into(),
    };
    let report = match args.executor {
        ExecutorKind::Local => engine::scheduler::run(&dag, &store, &opts, observer.as_ref()),
        ExecutorKind::Slurm => {
            opts.jobs = args.jobs.unwrap_or(256);
            let slurm = slurm_executor(loaded.executor, file, global)?;
            let report = engine::scheduler::run_on(&dag, &store, &opts, observer.as_ref(), &*slurm);
            eprintln!("slurm: {}", slurm.summary());
            // Its jobs have ended: a signal from here on has nothing to cancel.
            CANCEL_ON_SIGNAL.lock().unwrap().take();
            report
        }
    };
    observer.finish(&dag, &report);
    record_run(
        &store,
        global,
        file,
        &dag,
        &report,
        !args.targets.is_empty(),
    )?;
    for path in publish::publish(&dag, &store, &global.reports)? {
        if !args.json {
            eprintln!("report: {}", path.display());
        }
    }
    if args.json {
        print_json(&run_json(&dag, &report))?;
    }
    Ok(if report.ok() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Keeps what the run built under its file and variant, for `gc` and `runs`; a run of some
/// targets adds to the last record rather than replacing it.
fn record_run(
    store: &engine::Store,
    global: &Global,
    file: &Path,
    dag: &Dag,
    report: &engine::Outcomes,
    partial: bool,
) -> Result<()> {
    let stem = global.labels_stem(file);
    let file = file.display().to_string();
    let mut tasks: Vec<RunTask> = dag
        .order()
        .into_iter()
        .map(|i| {
            let t = dag.task(i);
            RunTask {
                label: t.label().to_string(),
                stage: t.stage.kind().to_string(),
                key: t.key,
            }
        })
        .collect();
    let mut ok = report.ok();
    if partial && let Some(last) = store.run_of(&file, &stem) {
        let new: std::collections::HashSet<String> =
            tasks.iter().map(|t| t.label.clone()).collect();
        tasks.extend(last.tasks.into_iter().filter(|t| !new.contains(&t.label)));
        ok &= last.ok;
    }
    store.record_run(&RunTrace {
        file,
        stem,
        sets: global.set_args.clone(),
        finished: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        ok,
        tasks,
    })
}

/// The run's Slurm executor: each job runs this binary's `build-key` on the same experiment,
/// `--set`s, `--name` and cache. Ctrl-C or SIGTERM cancels the jobs it submitted before exiting.
fn slurm_executor(spec: SlurmSpec, file: &Path, global: &Global) -> Result<Arc<Slurm>> {
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs();
    let run = format!("orchestrate-{}-{started}", std::process::id());
    let exe = std::env::current_exe().context("cannot find this program's path")?;
    let absolute = |p: &Path| {
        std::fs::canonicalize(p).with_context(|| format!("cannot resolve {}", p.display()))
    };
    let (file, cache) = (absolute(file)?, absolute(&global.cache)?);
    let logs = cache.join("slurm").join(&run);
    let mut variant_args: Vec<String> = Vec::new();
    for s in &global.set_args {
        variant_args.extend(["--set".to_string(), s.clone()]);
    }
    if let Some(name) = &global.name_arg {
        variant_args.extend(["--name".to_string(), name.clone()]);
    }
    let command = Box::new(move |key: &engine::Key, cpus: usize| {
        let mut words = vec![
            exe.display().to_string(),
            "--cache".to_string(),
            cache.display().to_string(),
        ];
        words.extend(variant_args.iter().cloned());
        words.extend([
            "build-key".to_string(),
            file.display().to_string(),
            key.hex(),
            format!("--threads={cpus}"),
        ]);
        words
    });
    let slurm = Slurm::new(spec, run, logs, command)?;
    *CANCEL_ON_SIGNAL.lock().unwrap() = Some(Arc::clone(&slurm));
    static HANDLER: std::sync::Once = std::sync::Once::new();
    let mut installed = Ok(());
    HANDLER.call_once(|| {
        installed = ctrlc::set_handler(|| {
            if let Some(slurm) = CANCEL_ON_SIGNAL.lock().unwrap().take() {
                eprintln!("cancelling the run's Slurm jobs");
                slurm.cancel_all();
            }
            std::process::exit(130);
        });
    });
    installed.context("cannot install the signal handler that cancels the Slurm jobs")?;
    Ok(slurm)
}

/// The Slurm executor of the run in progress, whose jobs a signal cancels.
static CANCEL_ON_SIGNAL: Mutex<Option<Arc<Slurm>>> = Mutex::new(None);

fn run_json(dag: &Dag, report: &engine::Outcomes) -> serde_json::Value {
    let tasks: Vec<_> = dag
        .order()
        .into_iter()
        .map(|i| {
            let t = dag.task(i);
            json!({
                "label": t.label(),
                "labels": t.labels,
                "stage": t.stage.kind(),
                "key": t.key,
                "result": report.outcomes[i.index()],
            })
        })
        .collect();
    json!({
        "ok": report.ok(),
        "built": report.built(),
        "cached": report.cached(),
        "failed": report.failed(),
        "skipped": report.skipped(),
        "tasks": tasks,
    })
}
