//! The libtorch worker: runs one job that the orchestrator hands it as a JSON file.
//!
//! It is a separate binary so that the orchestrator never loads libtorch (about 0.3 s per
//! process). Protocol: events on stdout, one JSON object per line (`{"progress": [done, total],
//! "status": "..."}`, and after a training `{"measured": {...}}`: its timings, which the stage's
//! manifest keeps since they are no part of the artifact); log lines on stderr; exit status 0 on
//! success, 1 with the error on stderr. Relative paths in a job are the cache's: the
//! orchestrator starts the worker in the cache folder.

use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use orchestrate::model::job::Job;
use orchestrate::model::numerics::Numerics;
use orchestrate::model::train::Progress;
use orchestrate::service::{GraspJob, ServeJob};

fn main() -> ExitCode {
    orchestrate::model::keep_freed_memory();
    match run(std::env::args().skip(1).collect()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// What every job says besides its own fields: the numerics class it runs under.
#[derive(serde::Deserialize)]
struct Header {
    numerics: Numerics,
}

fn run(args: Vec<String>) -> Result<()> {
    let [command, job_path] = args.as_slice() else {
        bail!(
            "usage: orchestrate-torch {}|grasp|serve JOB.json",
            Job::COMMANDS
        );
    };
    let text = std::fs::read(job_path).with_context(|| format!("cannot read {job_path}"))?;
    let numerics = serde_json::from_slice::<Header>(&text)
        .with_context(|| format!("{job_path}: a job names its `numerics` class"))?
        .numerics;
    // Before libtorch runs anything: this may execute the worker again in a pinned environment.
    numerics.enter()?;
    tch::set_num_threads(numerics.threads as i32);
    // Inter-op parallelism, which eager single-stream work does not use: one thread.
    tch::set_num_interop_threads(1);
    eprintln!(
        "{} on {}",
        numerics.describe(),
        orchestrate::model::numerics::cpu_vendor()
    );
    eprintln!(
        "libtorch threads: {} intra-op, {} inter-op",
        tch::get_num_threads(),
        tch::get_num_interop_threads()
    );
    match command.as_str() {
        "grasp" => {
            let job: GraspJob = serde_json::from_slice(&text)
                .with_context(|| format!("{job_path}: not a grasp job"))?;
            job.run()?;
            return Ok(());
        }
        "serve" => {
            let job: ServeJob = serde_json::from_slice(&text)
                .with_context(|| format!("{job_path}: not a serve job"))?;
            return orchestrate::service::http::serve(job);
        }
        _ => {}
    }
    let mut events = Events::default();
    let job = Job::parse(command, &text).with_context(|| job_path.clone())?;
    let (curves, timings) = match job {
        Job::Finetune(job) => job.run(&mut |p| events.training(p))?,
        Job::Train(job) => job.run(&mut |p| events.training(p))?,
        Job::Plan(job) => {
            let mut times = Vec::new();
            let record = job.run(&mut |planned, done, total, seconds| {
                times.push(seconds);
                eprintln!("frame {done}/{total}: planned in {seconds:.3} s");
                for f in planned.plan.iter().flat_map(|p| &p.fallbacks) {
                    eprintln!(
                        "frame {}: round {}: the mixture over {} elite grasps fell back to {} \
                         after: {}",
                        planned.frame,
                        f.round,
                        f.elite,
                        f.used,
                        f.failed.join("; ")
                    );
                }
                events.emit(
                    done as u64,
                    total as u64,
                    &format!("{seconds:.2} s per frame"),
                );
            })?;
            times.sort_by(f64::total_cmp);
            if let Some(median) = times.get(times.len() / 2) {
                eprintln!(
                    "median planning time {median:.3} s over {} frames",
                    times.len()
                );
            }
            eprintln!(
                "mixture fallbacks: {} rounds in {} of {} frames",
                record.fallbacks,
                record.frames_with_fallbacks,
                record.frames.len()
            );
            return Ok(());
        }
    };
    for e in &curves.epochs {
        eprintln!("{}", serde_json::to_string(e)?);
    }
    events.line(&serde_json::json!({ "measured": timings }));
    Ok(())
}

/// Writes progress events, at most a few per second, and a log line per epoch.
#[derive(Default)]
struct Events {
    last: Option<Instant>,
}

impl Events {
    fn training(&mut self, p: &Progress) {
        let now = Instant::now();
        let epoch_done = p.step == p.steps;
        if !epoch_done
            && self
                .last
                .is_some_and(|t| now - t < Duration::from_millis(200))
        {
            return;
        }
        self.last = Some(now);
        let done = ((p.epoch - 1) * p.steps + p.step) as u64;
        let total = (p.epochs * p.steps) as u64;
        let status = p.status();
        self.emit(done, total, &status);
        if epoch_done {
            eprintln!("{status}");
        }
    }
}

impl Events {
    fn emit(&self, done: u64, total: u64, status: &str) {
        self.line(&serde_json::json!({"progress": [done, total], "status": status}));
    }

    fn line(&self, line: &serde_json::Value) {
        let mut out = std::io::stdout().lock();
        // A closed pipe means the orchestrator is gone; the job itself decides success.
        let _ = writeln!(out, "{line}");
        let _ = out.flush();
    }
}
