//! Running the paper's pipeline in process on an experiment file, for the end-to-end tests
//! and benchmarks.

use std::path::Path;

#[allow(dead_code)] // Only the tests that compare bytes use it.
pub mod digest;
#[allow(dead_code)] // Only the guides' tests run walk-throughs.
pub mod guide;
mod scratch;
#[allow(dead_code)] // Only the service's test and bench start servers.
pub mod server;
#[allow(unused_imports)] // Not every binary that includes this module makes scratch folders.
pub use scratch::scratch;

use orchestrate::engine::{self, FileHasher, Options, Store};
use orchestrate::stages::{AssemblyPipeline, Experiment};

#[allow(dead_code)] // Used by `run_file`, which not every test binary uses.

/// `experiments/assembly.yaml`'s three steps, evaluated on two frames by the tiny base,
/// swept over the policy's iterations: trials, reports, episodes and a sweep's page in one
/// small run.
#[allow(dead_code)] // Only the assembly's and the criteria's tests sweep it.
pub const ASSEMBLY_SWEEP: [&str; 7] = [
    "finetune=null",
    "label.compare_isolated=false",
    "evaluate.models=[{name: base, title: Tiny base, model: {folder: tests/fixtures/tiny-gqcnn}, crop_size: 64}]",
    "evaluate.sets=[{name: tiny, camera: train, frames: 2, first_frame: 1000}]",
    "evaluate.policy.seed_samples=40",
    "evaluate.policy.samples_per_iteration=10",
    "sweep={grid: {evaluate.policy.iterations: [1, 2]}}",
];

/// `file` with `--set`s as the binary's pipeline loads it.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn load(
    file: &Path,
    sets: &[&str],
    files: &FileHasher,
) -> anyhow::Result<orchestrate::load::Loaded> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let sets = orchestrate::spec::parse_sets(&sets).unwrap();
    orchestrate::load::load(&AssemblyPipeline, file, &sets, files)
}

/// Runs `file` with `--set`s into the cache folder `cache`, two stages at a time.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn run_file(file: &Path, sets: &[&str], cache: &Path) -> (engine::Dag, engine::Outcomes) {
    run_file_jobs(file, sets, cache, 2)
}

/// The same with a budget of `jobs` threads (`-j`).
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn run_file_jobs(
    file: &Path,
    sets: &[&str],
    cache: &Path,
    jobs: usize,
) -> (engine::Dag, engine::Outcomes) {
    run_targets(file, sets, cache, jobs, &[])
}

/// The same, only the stage instances `targets` name and what they need (all for none).
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn run_targets(
    file: &Path,
    sets: &[&str],
    cache: &Path,
    jobs: usize,
    targets: &[&str],
) -> (engine::Dag, engine::Outcomes) {
    let files = FileHasher::open(cache.join("files.json"));
    let mut dag = load(file, sets, &files).unwrap().dag;
    files.save().unwrap();
    if !targets.is_empty() {
        let targets: Vec<String> = targets.iter().map(|t| t.to_string()).collect();
        dag = dag.select(&targets).unwrap();
    }
    let store = Store::open(cache).unwrap();
    let opts = Options {
        jobs,
        keep_going: false,
        order: Default::default(),
    };
    let report = engine::scheduler::run(&dag, &store, &opts, &engine::Quiet);
    (dag, report)
}

/// The shipped base on 2 frames of the peg, with a small search (60 seeds, 2 rounds of 20).
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub const TINY_EVALUATION: [&str; 6] = [
    "finetune=null",
    "evaluate.models=[{name: base, title: Shipped base, model: {folder: models/gqcnn-2.0-base}, crop_size: 96}]",
    "evaluate.sets=[{name: tiny, title: Two frames, camera: train, frames: 2, first_frame: 1000}]",
    "evaluate.policy.seed_samples=60",
    "evaluate.policy.samples_per_iteration=20",
    "evaluate.policy.iterations=2",
];

/// The command line in process on `experiments/peg.yaml`: `--cache`, `--reports`, the
/// `--set`s, then `command`.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn peg_cli(
    cache: &Path,
    reports: &Path,
    sets: &[&str],
    command: &str,
) -> std::process::ExitCode {
    let mut args: Vec<std::ffi::OsString> = vec!["orchestrate".into()];
    args.extend([
        "--cache".into(),
        cache.into(),
        "--reports".into(),
        reports.into(),
    ]);
    for s in sets {
        args.extend(["--set".into(), std::ffi::OsString::from(s)]);
    }
    args.extend([command.into(), "experiments/peg.yaml".into()]);
    orchestrate::main_with(&AssemblyPipeline, args)
}

/// The stem of the labels and the reports folder of `experiments/peg.yaml` run with these
/// `--set`s: the variant they make (`peg+...`), or `peg` without any.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn peg_variant(sets: &[&str]) -> String {
    let written: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let variation = orchestrate::load::variation_name(None, &written).unwrap();
    orchestrate::load::labels_stem(Path::new("experiments/peg.yaml"), variation.as_deref())
}

/// The output folder of the stage instance `label` (`variant/stage`).
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn out_dir(cache: &Path, dag: &engine::Dag, label: &str) -> std::path::PathBuf {
    let task = dag
        .graph
        .node_weights()
        .find(|t| t.label() == label)
        .unwrap_or_else(|| panic!("no stage instance {label}"));
    Store::open(cache).unwrap().out_dir(&task.key)
}

/// A closed 40 mm cube as an OBJ file in millimetres.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub const CUBE_MM: &str = "v 0 0 0\nv 40 0 0\nv 40 40 0\nv 0 40 0\nv 0 0 40\nv 40 0 40\nv 40 40 40\nv 0 40 40\n\
    f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

/// The paper's peg experiment as typed, read from `experiments/peg.yaml`.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn peg() -> Experiment {
    experiment("experiments/peg.yaml")
}

/// An experiment file's first experiment as typed.
#[allow(dead_code)]
pub fn experiment(file: &str) -> Experiment {
    orchestrate::spec::load::<Experiment>(Path::new(file), &[]).unwrap()[0]
        .experiment
        .clone()
}

/// The middle value (the upper one of an even count), for benchmark rounds.
#[allow(dead_code)]
pub fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// Runs `tests/numpy_checks/<script>` on `dir` with the project's Python (`.venv`, which has
/// NumPy) and fails the test with its error unless it passes.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn numpy_check(script: &str, dir: &Path) {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new(format!("{root}/.venv/bin/python"))
        .arg(format!("{root}/tests/numpy_checks/{script}"))
        .arg(dir)
        .output()
        .expect("the project's .venv (scripts/setup) provides numpy");
    assert!(
        out.status.success(),
        "{script} {}: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A one-node Slurm cluster on this machine (`scripts/local-slurm`), stopped when dropped.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub struct LocalSlurm {
    dir: std::path::PathBuf,
    /// The `SLURM_CONF` its commands need.
    pub conf: String,
}

#[allow(dead_code)]
impl LocalSlurm {
    pub fn start(dir: &Path) -> LocalSlurm {
        let out = std::process::Command::new("scripts/local-slurm")
            .arg("start")
            .arg(dir)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "the local cluster did not start: {stdout}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let conf = stdout
            .lines()
            .find_map(|l| l.strip_prefix("SLURM_CONF="))
            .expect("local-slurm prints SLURM_CONF")
            .to_string();
        LocalSlurm {
            dir: dir.to_path_buf(),
            conf,
        }
    }

    /// Kills the controller (SIGKILL) and starts it again on its saved state, or on none
    /// (`clear`: it forgets every job).
    pub fn crash_controller(&self, clear: bool) {
        let out = std::process::Command::new("scripts/local-slurm")
            .arg("crash-controller")
            .arg(&self.dir)
            .args(clear.then_some("--clear"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "the controller did not restart: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    pub fn stop(&self) {
        let _ = std::process::Command::new("scripts/local-slurm")
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

impl Drop for LocalSlurm {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The peg's labelled pick grasps, sampled and labelled by the pipeline itself in a scratch
/// cache (removed after), for the benches that take them.
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub fn peg_labels(scratch_name: &str) -> orchestrate::grasp::record::Labels {
    use orchestrate::engine::Output;
    let cache = scratch(scratch_name);
    let (dag, report) = run_file(
        Path::new("experiments/peg.yaml"),
        &["render=null", "finetune=null", "evaluate=null"],
        &cache,
    );
    assert!(report.ok());
    let labels = orchestrate::stages::LabelOutput::at(&out_dir(&cache, &dag, "peg/label"))
        .labels()
        .unwrap();
    let _ = std::fs::remove_dir_all(&cache);
    labels
}
