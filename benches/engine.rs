//! `cargo bench --bench engine`: the engine's own cost on a generated 1000-stage experiment.
//!
//! - no-op `plan` and no-op `run` as whole processes (what a user waits for), median of 15;
//! - scheduling overhead per stage: cold runs where every stage sleeps `WORK_MS`, compared
//!   with the time the work alone needs on the same number of workers; on the disk and on
//!   tmpfs, since creating files on this machine's ext4 costs far more than the engine.
//!
//! - side by side, when `snakemake` is on PATH (or named by $SNAKEMAKE): the same 1000-job
//!   workflow's no-op dry run and no-op run in Snakemake, the tool this one replaces in spirit.
//!
//! Like tests/processes.rs, this binary is also the program it measures: with
//! ORCHESTRATE_TESTBED_CLI set it is the `orchestrate` command line over the test stages.

#[path = "../tests/testbed/mod.rs"]
mod testbed;

use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

const CHILD_ENV: &str = "ORCHESTRATE_TESTBED_CLI";
const VARIANTS: usize = 200;
const WORK_MS: u64 = 5;
const JOBS: usize = 2;
const COLD_RUNS: usize = 5;

fn cli(args: &[&str]) -> Duration {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.env(CHILD_ENV, "1").args(args);
    timed(cmd)
}

fn timed(mut cmd: Command) -> Duration {
    let start = Instant::now();
    let out = cmd.output().unwrap();
    let elapsed = start.elapsed();
    assert!(
        out.status.success(),
        "{:?}: {}",
        cmd,
        String::from_utf8_lossy(&out.stderr)
    );
    elapsed
}

/// The same diamond, 200 times over, as a Snakefile; jobs write a file in Python (no shell).
fn snakefile() -> String {
    let mut s =
        format!("V = range({VARIANTS})\nrule all:\n    input: expand('out/{{i}}/s5.txt', i=V)\n");
    for (rule, inputs) in [
        ("s1", ""),
        ("s2", "s1"),
        ("s3", "s2"),
        ("s4", "s2"),
        ("s5", "s3 s4"),
    ] {
        let inputs: Vec<String> = inputs
            .split_whitespace()
            .map(|i| format!("'out/{{i}}/{i}.txt'"))
            .collect();
        s.push_str(&format!("rule {rule}:\n"));
        if !inputs.is_empty() {
            s.push_str(&format!("    input: {}\n", inputs.join(", ")));
        }
        s.push_str(&format!("    output: 'out/{{i}}/{rule}.txt'\n    run:\n        open(output[0], 'w').write('{rule}')\n"));
    }
    s
}

/// `$SNAKEMAKE`, else the one `scripts/setup --snakemake` put in the project's environment,
/// else the one on PATH.
fn snakemake() -> Option<String> {
    let venv = concat!(env!("CARGO_MANIFEST_DIR"), "/.venv/bin/snakemake");
    let exe = std::env::var("SNAKEMAKE").unwrap_or_else(|_| {
        if Path::new(venv).exists() {
            venv
        } else {
            "snakemake"
        }
        .into()
    });
    Command::new(&exe)
        .arg("--version")
        .output()
        .ok()?
        .status
        .success()
        .then_some(exe)
}

fn median(mut xs: Vec<Duration>) -> Duration {
    xs.sort();
    xs[xs.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() -> ExitCode {
    if std::env::var_os(CHILD_ENV).is_some() {
        let args = std::iter::once("orchestrate".into()).chain(std::env::args_os().skip(1));
        return orchestrate::main_with(&testbed::Testbed, args);
    }
    // `cargo bench` passes --bench; `cargo test --benches` would pass other flags: run only
    // for the former.
    if !std::env::args().any(|a| a == "--bench") {
        return ExitCode::SUCCESS;
    }
    // What a user waits for is a process that loads no libtorch; one that did would measure
    // libtorch's start (0.5 s), not the engine.
    let libraries = testbed::elf::needed_libraries(&std::env::current_exe().unwrap());
    assert!(
        !testbed::elf::names_libtorch(&libraries),
        "this bench's command line loads libtorch ({libraries:?}): build.rs must link benches \
         as it links the binary"
    );
    let dir = testbed::scratch("bench-engine");
    let p = |path: &Path| path.to_str().unwrap().to_string();

    // Scheduling overhead: cold runs where every stage does WORK_MS of work, each into a new
    // cache (deleting one between runs makes this ext4's discards slow down the next run).
    let work = testbed::write(
        &dir,
        "work.yaml",
        &testbed::diamond_sweep(VARIANTS, WORK_MS),
    );
    let stages = VARIANTS * 5;
    let ideal = Duration::from_millis(WORK_MS * stages as u64 / JOBS as u64);
    let cold_median = |root: &Path| {
        median(
            (0..COLD_RUNS)
                .map(|i| {
                    cli(&[
                        "run",
                        &p(&work),
                        "--cache",
                        &p(&root.join(format!("cold-{i}"))),
                        "-j",
                        &JOBS.to_string(),
                    ])
                })
                .collect(),
        )
    };
    let overhead =
        |cold: Duration| cold.saturating_sub(ideal).as_secs_f64() * JOBS as f64 / stages as f64;
    let cold_disk = cold_median(&dir);
    // The same on tmpfs: the engine's own cost, without the disk's file-creation latency.
    let shm = Path::new("/dev/shm")
        .is_dir()
        .then(|| testbed::scratch_in(Path::new("/dev/shm"), "bench-engine"));
    let cold_shm = shm.as_deref().map(cold_median);

    // No-op plan and run on a cached experiment.
    let work_cache = dir.join("cold-0");
    let noop_plan = median(
        (0..15)
            .map(|_| cli(&["plan", &p(&work), "--cache", &p(&work_cache)]))
            .collect(),
    );
    let noop_run = median(
        (0..15)
            .map(|_| cli(&["run", &p(&work), "--cache", &p(&work_cache)]))
            .collect(),
    );
    let check = median((0..15).map(|_| cli(&["check", &p(&work)])).collect());

    println!(
        "engine benchmark: {stages} stage instances ({VARIANTS} sweep variants x 5), {JOBS} workers"
    );
    println!(
        "  no-op plan (whole process)   median {:7.1} ms   target <= 100 ms",
        ms(noop_plan)
    );
    println!(
        "  no-op run  (whole process)   median {:7.1} ms   target <= 100 ms",
        ms(noop_run)
    );
    println!("  check      (whole process)   median {:7.1} ms", ms(check));
    for (place, cold) in [("disk (ext4)", Some(cold_disk)), ("tmpfs", cold_shm)] {
        let Some(cold) = cold else { continue };
        println!(
            "  cold run on {place:<11}     median {:7.1} ms   (the work alone on {JOBS} workers: {:.1} ms)",
            ms(cold),
            ms(ideal)
        );
        println!(
            "    scheduling overhead        {:7.3} ms per stage   target < 1 ms",
            overhead(cold) * 1e3
        );
    }

    if let Some(exe) = snakemake() {
        let wf = dir.join("snakemake");
        std::fs::create_dir_all(&wf).unwrap();
        testbed::write(&wf, "Snakefile", &snakefile());
        let sm = |extra: &[&str]| {
            let mut cmd = Command::new(&exe);
            cmd.current_dir(&wf)
                .args([
                    "--cores",
                    &JOBS.to_string(),
                    "--quiet",
                    "--rerun-triggers",
                    "mtime",
                ])
                .args(extra);
            cmd
        };
        // Snakemake runs about five such jobs a second here; make its outputs directly, in
        // dependency order, so that it too starts from a complete, up-to-date workflow.
        for i in 0..VARIANTS {
            let out = wf.join("out").join(i.to_string());
            std::fs::create_dir_all(&out).unwrap();
            for rule in ["s1", "s2", "s3", "s4", "s5"] {
                std::fs::write(out.join(format!("{rule}.txt")), rule).unwrap();
            }
        }
        let sm_plan = median((0..5).map(|_| timed(sm(&["--dry-run"]))).collect());
        let sm_run = median((0..5).map(|_| timed(sm(&[]))).collect());
        println!("  side by side with Snakemake, same 1000-job workflow, no-op (median of 5):");
        println!(
            "    dry run / plan   snakemake {:7.1} ms   orchestrate {:6.1} ms   {:5.0}x faster",
            ms(sm_plan),
            ms(noop_plan),
            sm_plan.as_secs_f64() / noop_plan.as_secs_f64()
        );
        println!(
            "    run              snakemake {:7.1} ms   orchestrate {:6.1} ms   {:5.0}x faster",
            ms(sm_run),
            ms(noop_run),
            sm_run.as_secs_f64() / noop_run.as_secs_f64()
        );
    } else {
        println!(
            "  (snakemake not found: `scripts/setup --snakemake`, put it on PATH or set $SNAKEMAKE for a side-by-side reference)"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    if let Some(shm) = shm {
        let _ = std::fs::remove_dir_all(shm);
    }
    ExitCode::SUCCESS
}
