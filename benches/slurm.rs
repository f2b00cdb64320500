//! `cargo bench --bench slurm`: what a stage costs to submit to Slurm, on the local one-node
//! cluster (`scripts/local-slurm`, started and stopped here).
//!
//! The tolerance sweep's 11 sample, label, render and build stages (2 frames each) from empty
//! caches with the release binary: once in process, then as Slurm jobs with the default poll
//! interval (2 s) and with 0.3 s. A stage's overhead is the time from its submission until the
//! scheduler saw it stored (its outcome's seconds) less the stage's own run time (its
//! manifest): sbatch, the wait in Slurm's queue, the job's start of `orchestrate build-key`
//! (reading the experiment, hashing its files) and the poll. Medians over the stages.
//!
//! Then a big sweep: the engine bench's generated experiment (1000 stage instances of the
//! test stages, 5 ms of work each, a 200-value sweep over diamonds of 5) as Slurm jobs, one
//! CPU each: the run's wall time, its Slurm calls (the executor's own summary: sbatch calls
//! and their seconds, squeue polls), the orchestrator's CPU time (its own and its sbatch and
//! squeue children's) as a share of one core over the run, and the cost per stage instance.
//! Like the engine bench, this binary is also the command line it runs in the jobs: with
//! ORCHESTRATE_TESTBED_CLI set it is `orchestrate` over the test stages.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::Instant;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;
use common::median;

#[path = "../tests/testbed/mod.rs"]
mod testbed;

const CHILD_ENV: &str = "ORCHESTRATE_TESTBED_CLI";
/// The big sweep: 200 variants of 5 stages.
const VARIANTS: usize = 200;

const SWEEP: &str = "experiments/peg-tolerance-sweep.yaml";

/// A cold run's wall time and its `--json` answer, with `executor` set (when some) and
/// `flags` after `run`.
fn run(
    conf: &str,
    cache: &Path,
    executor: Option<&str>,
    flags: &[&str],
) -> (f64, serde_json::Value) {
    let _ = std::fs::remove_dir_all(cache);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_orchestrate"));
    cmd.env("SLURM_CONF", conf).arg("--cache").arg(cache);
    cmd.arg("--reports").arg(cache.join("reports"));
    for s in ["finetune=null", "evaluate=null", "render.frames=2"]
        .into_iter()
        .chain(executor)
    {
        cmd.args(["--set", s]);
    }
    cmd.args(["run", SWEEP, "--json"]).args(flags);
    let start = Instant::now();
    let out = cmd.output().unwrap();
    let wall = start.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (wall, serde_json::from_slice(&out.stdout).unwrap())
}

/// Each stored artifact's own run time, by key.
fn own_seconds(cache: &Path) -> BTreeMap<String, f64> {
    let mut seconds = BTreeMap::new();
    for shard in std::fs::read_dir(cache.join("objects")).unwrap() {
        for artifact in std::fs::read_dir(shard.unwrap().path()).unwrap() {
            let dir = artifact.unwrap().path();
            let m: serde_json::Value =
                serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
            seconds.insert(
                m["key"].as_str().unwrap().to_string(),
                m["seconds"].as_f64().unwrap(),
            );
        }
    }
    seconds
}

/// CPU seconds (user + system) of this process's waited-for children so far.
fn children_cpu() -> f64 {
    // SAFETY: getrusage writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

/// The generated 1000-instance sweep as Slurm jobs, one per instance or as job arrays: wall
/// time, the executor's summary and the orchestrator's share of one core.
fn big_sweep(conf: &str, dir: &Path, arrays: bool) {
    let file = testbed::write(
        dir,
        "big-sweep.yaml",
        &format!(
            "{}executor: {{poll_seconds: 2, cpus: 1, arrays: {arrays}, resources: {{default: \
             {{mem: 100M, time: '0:10:00'}}}}}}\n",
            testbed::diamond_sweep(VARIANTS, 5)
        ),
    );
    let cache = dir.join(format!("big-cache-{arrays}"));
    let before = children_cpu();
    let start = Instant::now();
    let out = Command::new(std::env::current_exe().unwrap())
        .env(CHILD_ENV, "1")
        .env("SLURM_CONF", conf)
        .arg("--cache")
        .arg(&cache)
        .args([
            "run",
            file.to_str().unwrap(),
            "--executor",
            "slurm",
            "--json",
        ])
        .output()
        .unwrap();
    let wall = start.elapsed().as_secs_f64();
    let cpu = children_cpu() - before;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let answer: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let stages = VARIANTS * 5;
    assert_eq!(answer["built"], stages as u64, "{answer}");
    let summary = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("slurm: "))
        .find(|l| l.contains("sbatch calls"))
        .unwrap_or("(no summary)");
    println!(
        "big sweep{}: {stages} stage instances (5 ms of work each) as Slurm jobs of 1 CPU on the \
         node's {} CPUs: {wall:.1} s ({:.3} s per instance, {:.2} s of a CPU each); \
         the orchestrator used {cpu:.1} CPU s, {:.1}% of one core over the run; {summary}",
        if arrays { ", as job arrays" } else { "" },
        std::thread::available_parallelism().map_or(1, usize::from),
        wall / stages as f64,
        wall * 2.0 / stages as f64,
        100.0 * cpu / wall
    );
}

fn main() -> ExitCode {
    if std::env::var_os(CHILD_ENV).is_some() {
        let args = std::iter::once("orchestrate".into()).chain(std::env::args_os().skip(1));
        return orchestrate::main_with(&testbed::Testbed, args);
    }
    if !std::env::args().any(|a| a == "--bench") {
        return ExitCode::SUCCESS;
    }
    let dir = common::scratch("bench-slurm");
    let out = Command::new("scripts/local-slurm")
        .arg("start")
        .arg(dir.join("cluster"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let conf = stdout
        .lines()
        .find_map(|l| l.strip_prefix("SLURM_CONF="))
        .unwrap()
        .to_string();

    let cache = dir.join("cache");
    let (local, _) = run(&conf, &cache, None, &[]);
    println!("in process: {local:.2} s for the 11 stages");
    for poll in [2.0, 0.3] {
        let executor = format!(
            "executor={{poll_seconds: {poll}, cpus: 1, resources: {{default: {{mem: 500M}}}}}}"
        );
        let (wall, answer) = run(&conf, &cache, Some(&executor), &["--executor", "slurm"]);
        assert_eq!(
            answer["built"],
            answer["tasks"].as_array().unwrap().len(),
            "{answer}"
        );
        let own = own_seconds(&cache);
        let overheads: Vec<f64> = answer["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["result"]["seconds"].as_f64().unwrap() - own[t["key"].as_str().unwrap()])
            .collect();
        let n = overheads.len();
        let worst = overheads.iter().copied().fold(0.0, f64::max);
        println!(
            "slurm, poll every {poll} s: {wall:.2} s for the {n} stages ({:.1}x in process); \
             overhead per stage median {:.2} s, largest {worst:.2} s",
            wall / local,
            median(overheads)
        );
    }
    for arrays in [false, true] {
        big_sweep(&conf, &dir, arrays);
    }
    let _ = Command::new("scripts/local-slurm")
        .arg("stop")
        .arg(dir.join("cluster"))
        .status();
    let _ = std::fs::remove_dir_all(&dir);
    ExitCode::SUCCESS
}
