//! The Slurm executor on a real one-node cluster that the test starts and stops itself
//! (`scripts/local-slurm`: Debian's slurm-wlm and munge, installed when missing): the
//! tolerance sweep's sample, label, render and build stages as Slurm jobs give a local run's
//! keys and outputs; an orchestrator stopped halfway cancels its jobs, and a rerun submits
//! only what is missing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

const SWEEP: &str = "experiments/peg-tolerance-sweep.yaml";
const SETS: [&str; 4] = [
    "finetune=null",
    "evaluate=null",
    "render.frames=2",
    "executor={poll_seconds: 0.3, cpus: 1, resources: {default: {mem: 500M, time: '0:10:00'}}}",
];

/// The local cluster, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    slurm: common::LocalSlurm,
    conf: String,
}

impl Cluster {
    fn start() -> Cluster {
        let dir = common::scratch("slurm-cluster");
        let slurm = common::LocalSlurm::start(&dir);
        let conf = slurm.conf.clone();
        Cluster { dir, slurm, conf }
    }

    /// This binary with the cluster's configuration, on the tolerance sweep.
    fn orchestrate(&self, cache: &Path, args: &[&str]) -> Command {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_orchestrate"));
        cmd.env("SLURM_CONF", &self.conf)
            .arg("--cache")
            .arg(cache)
            .arg("--reports")
            .arg(cache.join("reports"));
        for s in SETS {
            cmd.args(["--set", s]);
        }
        cmd.args(args);
        cmd
    }

    /// A successful run of the sweep as Slurm jobs: its `--json` answer.
    fn on_slurm(&self, cache: &Path) -> serde_json::Value {
        let out = self
            .orchestrate(cache, &["run", SWEEP, "--executor", "slurm", "--json"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        serde_json::from_slice(&out.stdout).unwrap()
    }

    /// A run of the sweep as Slurm jobs with one more `--set`, which must succeed: its
    /// stderr.
    fn succeeded_with(&self, cache: &Path, set: &str) -> String {
        let out = self
            .orchestrate(cache, &["--set", set, "run", SWEEP, "--executor", "slurm"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{stderr}");
        stderr
    }

    /// A run of the sweep as Slurm jobs with one more `--set`, which must fail: its `--json`
    /// answer.
    fn failed_run(&self, cache: &Path, set: &str) -> serde_json::Value {
        let out = self
            .orchestrate(
                cache,
                &["--set", set, "run", SWEEP, "--executor", "slurm", "--json"],
            )
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        serde_json::from_slice(&out.stdout).unwrap()
    }

    /// The prefix of the job names of the run `child`, once its first job is known to Slurm.
    fn first_job_of(&self, child: &Child) -> String {
        let prefix = format!("orchestrate-{}-", child.id());
        let start = Instant::now();
        while !self.jobs().iter().any(|(n, _)| n.starts_with(&prefix)) {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "no job was submitted"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        prefix
    }

    /// `(job name, state)` of every job the controller knows.
    fn jobs(&self) -> Vec<(String, String)> {
        let out = Command::new("squeue")
            .env("SLURM_CONF", &self.conf)
            .args(["--noheader", "--states=all", "--format=%j|%T"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split_once('|'))
            .map(|(n, s)| (n.to_string(), s.to_string()))
            .collect()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        self.slurm.stop();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Every stored artifact's output files by key, as bytes.
fn outputs(cache: &Path) -> BTreeMap<String, BTreeMap<String, Vec<u8>>> {
    fn walk(dir: &Path, prefix: &str, files: &mut BTreeMap<String, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let name = format!("{prefix}{}", path.file_name().unwrap().to_string_lossy());
            if path.is_dir() {
                walk(&path, &format!("{name}/"), files);
            } else {
                files.insert(name, std::fs::read(&path).unwrap());
            }
        }
    }
    let mut stored = BTreeMap::new();
    for shard in std::fs::read_dir(cache.join("objects")).unwrap() {
        for artifact in std::fs::read_dir(shard.unwrap().path()).unwrap() {
            let dir = artifact.unwrap().path();
            assert!(
                dir.join("manifest.json").is_file(),
                "half an artifact: {}",
                dir.display()
            );
            let mut files = BTreeMap::new();
            walk(&dir.join("out"), "", &mut files);
            stored.insert(
                dir.file_name().unwrap().to_string_lossy().into_owned(),
                files,
            );
        }
    }
    stored
}

fn wait_for(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(start.elapsed() < limit, "the orchestrator did not end");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn slurm_jobs_build_what_a_local_run_builds_and_a_stopped_run_cancels_its_jobs() {
    let cluster = Cluster::start();
    let (local, remote, stopped) = (
        common::scratch("slurm-local"),
        common::scratch("slurm-remote"),
        common::scratch("slurm-stopped"),
    );

    let status = cluster
        .orchestrate(&local, &["run", SWEEP])
        .status()
        .unwrap();
    assert!(status.success());
    let run = cluster.on_slurm(&remote);
    let expected = outputs(&local);
    assert_eq!(expected.len(), 11, "{:?}", expected.keys());
    assert_eq!(outputs(&remote), expected);
    // Each stage instance was a job of the run, named after it, and ended COMPLETED.
    let ours: Vec<(String, String)> = cluster
        .jobs()
        .into_iter()
        .filter(|(name, _)| name.contains(":peg-tolerance-sweep"))
        .collect();
    assert_eq!(ours.len(), expected.len(), "{ours:?} for {run}");
    assert!(
        ours.iter().all(|(_, state)| state == "COMPLETED"),
        "{ours:?}"
    );
    let logs = std::fs::read_dir(remote.join("slurm")).unwrap().count();
    assert_eq!(logs, 1, "one folder of job logs per run");

    // Stopped once its first job is known to Slurm: its jobs are cancelled, the store holds
    // only whole artifacts, and a rerun submits the rest.
    let mut child = cluster
        .orchestrate(&stopped, &["run", SWEEP, "--executor", "slurm"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let prefix = cluster.first_job_of(&child);
    // SAFETY: kill with a valid pid and signal.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = wait_for(&mut child, Duration::from_secs(30));
    assert_eq!(status.code(), Some(130));
    let active = |cluster: &Cluster| {
        cluster
            .jobs()
            .into_iter()
            .filter(|(n, s)| {
                n.starts_with(&prefix) && !["CANCELLED", "COMPLETED"].contains(&s.as_str())
            })
            .collect::<Vec<_>>()
    };
    let start = Instant::now();
    while !active(&cluster).is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "jobs left: {:?}",
            active(&cluster)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let jobs = cluster.jobs();
    assert!(
        jobs.iter()
            .any(|(n, s)| n.starts_with(&prefix) && s == "CANCELLED"),
        "{jobs:?}"
    );
    let built_before = outputs(&stopped);
    assert!(built_before.len() < expected.len());
    let rerun = cluster.on_slurm(&stopped);
    assert_eq!(
        rerun["built"],
        (expected.len() - built_before.len()) as u64,
        "{rerun}"
    );
    assert_eq!(outputs(&stopped), expected);

    // A stage that fails in its job fails the run with its log's end; fail-fast skips the rest.
    let failing = common::scratch("slurm-failing");
    let run = cluster.failed_run(&failing, "label.tolerance.position_m=0.000001");
    let failed: Vec<&serde_json::Value> = run["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["result"]["outcome"] == "failed")
        .collect();
    assert!(!failed.is_empty(), "{run}");
    for t in &failed {
        assert_eq!(t["stage"], "label", "{t}");
        let error = t["result"]["error"].as_str().unwrap();
        assert!(error.starts_with("slurm job "), "{error}");
        assert!(error.contains("no pick grasp is valid"), "{error}");
    }
    assert!(run["skipped"].as_u64().unwrap() > 0, "{run}");

    // With the executor's defaults (4 CPUs for a stage that uses all it is given, 2 GB, an
    // hour) on a node with fewer CPUs: the requests are capped to the node, said once, and
    // the run ends with the same bytes (it used to wait for ever, PENDING PartitionConfig).
    let defaults = common::scratch("slurm-defaults");
    let stderr = cluster.succeeded_with(&defaults, "executor={poll_seconds: 0.3}");
    assert_eq!(
        stderr.matches("its largest node has").count(),
        1,
        "{stderr}"
    );
    assert_eq!(outputs(&defaults), expected);

    // As job arrays: the instances that become ready together (the sweep's three samples,
    // then its labels, ...) go out as one array per size, in fewer sbatch calls, with the
    // same bytes.
    let arrays = common::scratch("slurm-arrays");
    let stderr = cluster.succeeded_with(&arrays, "executor.arrays=true");
    assert_eq!(outputs(&arrays), expected);
    let calls: usize = stderr
        .lines()
        .find_map(|l| {
            l.strip_prefix("slurm: ")?
                .split(" sbatch calls")
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no summary in {stderr}"));
    assert!(calls < expected.len(), "{calls} sbatch calls: {stderr}");
    assert!(
        cluster.jobs().iter().any(|(name, _)| name.ends_with("_x3")),
        "{:?}",
        cluster.jobs()
    );

    // A request no node can give fails at once with the pending reason and what to change.
    let stuck = common::scratch("slurm-stuck");
    let start = Instant::now();
    let run = cluster.failed_run(
        &stuck,
        "executor={poll_seconds: 0.3, sbatch: ['--cpus-per-task=512']}",
    );
    assert!(start.elapsed() < Duration::from_secs(60));
    let errors: Vec<&str> = run["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|t| t["result"]["error"].as_str())
        .collect();
    assert!(
        errors
            .iter()
            .any(|e| e.contains("which does not clear by itself") && e.contains("executor.cpus")),
        "{errors:?}"
    );
    // The controller crashes while the run's first jobs wait (`--begin` holds them a few
    // seconds) and comes back having forgotten every job: none had started, so each is
    // submitted again, said so, and the run ends with the local run's bytes.
    let crashed = common::scratch("slurm-crashed");
    let mut child = cluster
        .orchestrate(
            &crashed,
            &[
                "--set",
                "executor.sbatch=['--begin=now+3']",
                "run",
                SWEEP,
                "--executor",
                "slurm",
            ],
        )
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    cluster.first_job_of(&child);
    // Read as it comes, so that a full pipe never stops the run.
    let mut pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        std::io::Read::read_to_string(&mut pipe, &mut text).unwrap();
        text
    });
    cluster.slurm.crash_controller(true);
    let status = wait_for(&mut child, Duration::from_secs(300));
    let stderr = reader.join().unwrap();
    assert!(status.success(), "{stderr}");
    assert!(
        stderr.contains("lost by the controller before it started"),
        "{stderr}"
    );
    assert_eq!(outputs(&crashed), expected);

    for dir in [
        local, remote, stopped, failing, defaults, arrays, stuck, crashed,
    ] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}
