//! `cargo bench --bench slurm`: what a stage costs to submit to Slurm, on the local one-node
//! cluster (`scripts/local-slurm`, started and stopped here).
//!
//! The tolerance sweep's 11 sample, label, render and build stages (2 frames each) from empty
//! caches with the release binary: once in process, then as Slurm jobs with the default poll
//! interval (2 s) and with 0.3 s. A stage's overhead is the time from its submission until the
//! scheduler saw it stored (its outcome's seconds) less the stage's own run time (its
//! manifest): sbatch, the wait in Slurm's queue, the job's start of `orchestrate build-key`
//! (reading the experiment, hashing its files) and the poll. Medians over the stages.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

#[path = "../tests/common/mod.rs"]
mod common;
use common::median;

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

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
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
    let _ = Command::new("scripts/local-slurm")
        .arg("stop")
        .arg(dir.join("cluster"))
        .status();
    let _ = std::fs::remove_dir_all(&dir);
}
