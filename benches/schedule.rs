//! `cargo bench --bench schedule`: the cold peg experiment (the release binary; setup and build
//! excluded) from three empty caches, one after the other in this run: `--schedule serial`
//! (each stage alone with its grant of the whole budget: the standalone times), `--schedule
//! fifo` (the scheduler as it was: first come, first served, `-j` stages at a time) and the
//! default, the critical path first within the thread budget. Prints each run's wall time and
//! the stages' CPU seconds (from their manifests), and the lower bound max(critical path, work
//! / cores) from the standalone times. `SCHEDULE_EXPERIMENT=file.yaml` runs another experiment.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use orchestrate::engine::{FileHasher, critical};
use orchestrate::stages::AssemblyPipeline;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;

/// Per stage instance label: (wall seconds, CPU seconds) from the manifests in `cache`.
fn stage_times(cache: &Path) -> BTreeMap<String, (f64, f64)> {
    let mut times = BTreeMap::new();
    for shard in std::fs::read_dir(cache.join("objects")).unwrap() {
        for artifact in std::fs::read_dir(shard.unwrap().path()).unwrap() {
            let path = artifact.unwrap().path().join("manifest.json");
            let m: serde_json::Value =
                serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
            let seconds = m["seconds"].as_f64().unwrap();
            let cpu = m["cpu_seconds"].as_f64().unwrap_or(0.0);
            for label in m["labels"].as_array().unwrap() {
                times.insert(label.as_str().unwrap().to_string(), (seconds, cpu));
            }
        }
    }
    times
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let file = std::env::var("SCHEDULE_EXPERIMENT").unwrap_or("experiments/peg.yaml".into());
    let exe = env!("CARGO_BIN_EXE_orchestrate");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let scratch = common::scratch("bench-schedule");
    let files = FileHasher::open(scratch.join("files.json"));
    let dag = orchestrate::load::load(&AssemblyPipeline, Path::new(&file), &[], &files)
        .unwrap()
        .dag;
    println!("{file}: {} stages, {cores} cores", dag.len());

    let mut runs = Vec::new();
    for mode in ["serial", "fifo", "critical-path"] {
        let cache = scratch.join(mode).join("cache");
        let reports = scratch.join(mode).join("reports");
        let start = Instant::now();
        let out = Command::new(exe)
            .arg("--cache")
            .arg(&cache)
            .arg("--reports")
            .arg(&reports)
            .args(["run", &file, "--schedule", mode])
            .output()
            .unwrap();
        let wall = start.elapsed().as_secs_f64();
        assert!(
            out.status.success(),
            "{mode}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let times = stage_times(&cache);
        let cpu: f64 = times.values().map(|t| t.1).sum();
        println!("{mode}: {wall:.1} s wall, {cpu:.1} CPU seconds in the stages");
        runs.push((mode, wall, cpu, times));
    }

    // The lower bound from the standalone (serial) times.
    let standalone = &runs[0].3;
    let durations: Vec<f64> = dag
        .graph
        .node_weights()
        .map(|t| standalone.get(t.label()).map_or(0.0, |s| s.0))
        .collect();
    let all = vec![true; dag.len()];
    let expected = critical::expected(&dag, &durations, &all, cores);
    let work: f64 = standalone.values().map(|s| s.1).sum();
    let bound = expected.critical_seconds.max(work / cores as f64);
    let path: Vec<&str> = expected
        .critical_path
        .iter()
        .map(|&i| dag.task(i).label())
        .collect();
    println!(
        "standalone: critical path {:.1} s ({}), work {work:.1} CPU seconds / {cores} cores = \
         {:.1} s; lower bound {bound:.1} s",
        expected.critical_seconds,
        path.join(" -> "),
        work / cores as f64
    );
    println!("\n| schedule | wall (s) | CPU (s) | wall / (CPU / cores) | wall / lower bound |");
    println!("|---|---|---|---|---|");
    for (mode, wall, cpu, _) in &runs {
        println!(
            "| {mode} | {wall:.1} | {cpu:.1} | {:.2} | {:.2} |",
            wall / (cpu / cores as f64),
            wall / bound
        );
    }
    let (fifo, new) = (runs[1].1, runs[2].1);
    println!(
        "\ncritical path / fifo wall: {:.2} (target <= 0.85); critical path / lower bound: \
         {:.2} (target <= 1.1)",
        new / fifo,
        new / bound
    );
    let _ = std::fs::remove_dir_all(&scratch);
}
