//! Test-only stages for the engine's tests: a pipeline whose experiment file spells out the DAG.
//!
//! ```yaml
//! runlog: runs.log          # every execution appends "label key" here (not part of any key)
//! stages:
//!   a: {params: {n: 1}}
//!   b: {after: [a], params: {crop: 64}, work_ms: 20}
//!   m: {files: {mesh: part.stl}}
//! ```
//! Each stage writes `value.txt`, a digest of its name, parameters and its inputs' values, so a
//! test can tell what a stage saw; `work_ms` sleeps in slices, writing partial output first so
//! that a killed run leaves something half-written behind in staging.
#![allow(dead_code)]

#[path = "../common/elf.rs"]
pub mod elf;
#[path = "../common/scratch.rs"]
mod scratch;
#[allow(unused_imports)] // `scratch_in` is the benchmark's.
pub use scratch::{scratch, scratch_in};

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Result, bail};
use orchestrate::engine::{Context, Declared, Input, Instance, Pipeline, Stage};
use orchestrate::spec::FilePath;
use serde::Deserialize;
use serde_json::{Value as Json, json};

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub struct TestExperiment {
    #[serde(default)]
    pub runlog: Option<FilePath>,
    pub stages: BTreeMap<String, TestStage>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct TestStage {
    #[serde(default)]
    pub after: Vec<String>,
    #[serde(default)]
    pub params: Json,
    #[serde(default)]
    pub files: BTreeMap<String, FilePath>,
    #[serde(default)]
    pub work_ms: u64,
    #[serde(default)]
    pub fail: bool,
    /// The threads it declares to the scheduler (not a parameter: a count of threads must not
    /// change a result).
    #[serde(default = "one")]
    pub threads: usize,
    /// Its value published to `reports/<variant>/`.
    #[serde(default)]
    pub publish: bool,
}

fn one() -> usize {
    1
}

pub struct Testbed;

/// 5 stages per variant (a diamond: s1 -> s2 -> {s3, s4} -> s5) and a sweep of `variants`
/// values over the first stage's parameter, so that all `5 * variants` stage instances are
/// distinct; each stage works `work_ms`. The benches' generated experiment.
pub fn diamond_sweep(variants: usize, work_ms: u64) -> String {
    let values: Vec<String> = (0..variants).map(|i| i.to_string()).collect();
    format!(
        "stages:
  s1: {{params: {{i: 0}}, work_ms: {work_ms}}}
  s2: {{after: [s1], params: {{frames: 20}}, work_ms: {work_ms}}}
  s3: {{after: [s2], params: {{crop: 128}}, work_ms: {work_ms}}}
  s4: {{after: [s2], params: {{epochs: 60}}, work_ms: {work_ms}}}
  s5: {{after: [s3, s4], params: {{frames: 40}}, work_ms: {work_ms}}}
sweep:
  grid:
    stages.s1.params.i: [{}]
",
        values.join(", ")
    )
}

impl Pipeline for Testbed {
    type Experiment = TestExperiment;

    fn stages(&self, exp: &TestExperiment) -> Result<Vec<Instance>> {
        Ok(exp
            .stages
            .iter()
            .map(|(name, s)| {
                let instance = Instance::new(
                    name.clone(),
                    Step {
                        name: name.clone(),
                        spec: s.clone(),
                        runlog: exp.runlog.as_ref().map(|p| p.0.clone()),
                    },
                );
                if s.publish {
                    instance.published()
                } else {
                    instance
                }
            })
            .collect())
    }

    /// A step's value, its first 8 digits.
    fn metrics(&self, _kind: &str, out: &Path) -> Result<Vec<(String, String)>> {
        let value = std::fs::read_to_string(out.join(VALUE))?;
        Ok(vec![("value".to_string(), value[..8].to_string())])
    }
}

pub struct Step {
    name: String,
    spec: TestStage,
    runlog: Option<PathBuf>,
}

pub const VALUE: &str = "value.txt";

/// Written out, as a stage of another crate may: the derive is a convenience, the trait the
/// contract.
impl Declared for Step {
    fn params(&self) -> Json {
        json!({"name": self.name, "params": self.spec.params, "work_ms": self.spec.work_ms, "fail": self.spec.fail})
    }
    fn inputs(&self) -> Vec<Input> {
        let mut inputs: Vec<Input> = self.spec.after.iter().map(|a| Input::task(a, a)).collect();
        inputs.extend(
            self.spec
                .files
                .iter()
                .map(|(role, path)| Input::file(role, path.0.clone())),
        );
        inputs
    }
}

impl Stage for Step {
    fn kind(&self) -> &'static str {
        "step"
    }
    fn version(&self) -> u32 {
        1
    }
    fn outputs(&self) -> Vec<String> {
        vec![VALUE.to_string()]
    }
    fn threads(&self) -> usize {
        self.spec.threads
    }
    fn expected_seconds(&self) -> f64 {
        self.spec.work_ms as f64 / 1000.0
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        if let Some(log) = &self.runlog {
            let mut f = std::fs::File::options()
                .create(true)
                .append(true)
                .open(log)?;
            // One write per line: `writeln!` on a File makes a write per piece, and two
            // processes appending at once then tear each other's lines.
            f.write_all(format!("{} {}\n", self.name, ctx.key()).as_bytes())?;
        }
        let mut digest = blake3::Hasher::new();
        digest.update(self.params().to_string().as_bytes());
        for input in self.inputs() {
            let path = ctx.input(&input.role)?.to_path_buf();
            let bytes = if path.is_dir() {
                std::fs::read(path.join(VALUE))?
            } else {
                std::fs::read(&path)?
            };
            digest.update(&bytes);
        }
        let value = digest.finalize().to_hex().to_string();
        let out = ctx.out_dir().join(VALUE);
        // Half the output first, so that a kill in the middle leaves a torn file in staging.
        std::fs::write(&out, &value[..32])?;
        let slices = self.spec.work_ms.div_ceil(10).max(1);
        for i in 0..slices {
            std::thread::sleep(Duration::from_millis(self.spec.work_ms.min(10)));
            ctx.progress(i + 1, slices);
        }
        if self.spec.fail {
            bail!("stage {} was told to fail", self.name);
        }
        std::fs::write(&out, &value)?;
        ctx.log(format!("wrote {value}"));
        Ok(())
    }
}

/// A scratch folder with `exp.yaml` holding `text`, and where its cache goes.
pub struct Fixture {
    pub dir: PathBuf,
    pub file: PathBuf,
    pub cache: PathBuf,
}

pub fn fixture(name: &str, text: &str) -> Fixture {
    let dir = scratch(name);
    let file = write(&dir, "exp.yaml", text);
    let cache = dir.join("cache");
    Fixture { dir, file, cache }
}

pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Lines of the run log: one per stage execution.
pub fn runs(log: &Path) -> Vec<String> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(str::to_string)
        .collect()
}
