//! The pipeline's wiring: which stage instances an experiment makes, under which names, with
//! which inputs. Instance names are made here only and handed to the stages that read them.

use anyhow::Result;

use super::{Experiment, kinds};
use crate::engine::stage::SweepVariant;
use crate::engine::{Instance, Pipeline};
use crate::spec::Invalid;

mod over_steps;
mod part;
mod pretrain;
mod sweep;

/// The stage instance names of the paper's pipeline.
pub mod names {
    pub const SAMPLE_PICK: &str = "sample.pick";
    pub const SAMPLE_PLACE: &str = "sample.place";
    pub const LABEL: &str = "label";
    /// With `label.compare_isolated`: the place grasps and labels with the part alone, and
    /// the comparison.
    pub const SAMPLE_PLACE_ALONE: &str = "sample.place.alone";
    pub const LABEL_ALONE: &str = "label.alone";
    pub const ISOLATION: &str = "isolation";
    pub const RENDER: &str = "render";
    pub const BUILD: &str = "build";
    pub const FINETUNE: &str = "finetune";
    pub const CORPUS: &str = "corpus";
    pub const PRETRAIN: &str = "pretrain";
    pub const REPORT: &str = "report";
    /// An assembly's episodes over its steps.
    pub const EPISODES: &str = "episodes";
    /// The report over every variant of a sweep.
    pub const SWEEP_REPORT: &str = "sweep-report";

    /// A chunk of the pretraining chain that ends at `epoch`; the last chunk is `PRETRAIN`.
    pub fn pretrain_chunk(epoch: usize) -> String {
        format!("{PRETRAIN}.epoch-{epoch}")
    }

    /// The unlabelled frames of an evaluation set.
    pub fn render_set(set: &str) -> String {
        format!("render.{set}")
    }

    /// A model's plans on a set.
    pub fn policy(model: &str, set: &str) -> String {
        format!("policy.{model}.{set}")
    }

    /// The robot check of a model's plans on a set.
    pub fn evaluate(model: &str, set: &str) -> String {
        format!("evaluate.{model}.{set}")
    }

    /// With a model over every step of an assembly (`model: assembly`), among the assembly's
    /// own stages: the steps' datasets merged, the network trained on them, and its plans and
    /// their robot check at each step.
    pub const BUILD_OVER_STEPS: &str = "build.steps";
    pub const FINETUNE_OVER_STEPS: &str = "finetune.steps";

    pub fn policy_over_steps(model: &str, set: &str, step: &str) -> String {
        format!("{}@{step}", policy(model, set))
    }

    pub fn evaluate_over_steps(model: &str, set: &str, step: &str) -> String {
        format!("{}@{step}", evaluate(model, set))
    }
}

/// The paper's method as a pipeline: an experiment's assembly task becomes the sample, label,
/// render, build, fine-tune, policy, evaluate and report instances of each variant, and a
/// sweep's aggregates.
pub struct AssemblyPipeline;

/// An experiment file's keys: the experiment's, and the section that the spec layer reads once
/// for the whole run. Only its schema is used, for `orchestrate schema`.
#[derive(schemars::JsonSchema)]
#[expect(dead_code, reason = "never built: only its schema is read")]
struct ExperimentFile {
    /// Files merged under this mapping in order, key by key, this file's own keys winning: a
    /// path or a list of paths, relative to this file. Any mapping may have one (`part:
    /// {include: parts/peg.yaml}`).
    #[serde(default)]
    include: Option<Include>,
    /// Variants of this experiment, each the file with other values at key paths (the spec
    /// layer expands them before anything else is read).
    #[serde(default)]
    sweep: Option<Sweep>,
    #[serde(flatten)]
    experiment: Experiment,
    /// How `run --executor slurm` submits the stages (partition, account, resources); no
    /// part of any key, and the same for every variant of a sweep.
    #[serde(default)]
    executor: crate::slurm::SlurmSpec,
}

#[derive(schemars::JsonSchema)]
#[serde(untagged)]
#[expect(dead_code, reason = "never built: only its schema is read")]
enum Include {
    One(String),
    Many(Vec<String>),
}

#[derive(schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
#[expect(dead_code, reason = "never built: only its schema is read")]
struct Sweep {
    /// Every combination of the lists' values: `build.crop_size: [64, 128]`, a key path to a
    /// list of values (a list item by its index, `evaluate.sets[0].frames`).
    #[serde(default)]
    grid: std::collections::BTreeMap<String, Vec<serde_json::Value>>,
    /// Lists of one length in lockstep: the i-th values of every key go together.
    #[serde(default)]
    zip: std::collections::BTreeMap<String, Vec<serde_json::Value>>,
}

impl Pipeline for AssemblyPipeline {
    type Experiment = Experiment;

    fn reference(&self) -> String {
        crate::spec::reference::reference::<ExperimentFile>()
    }

    fn split(&self, e: &Experiment) -> Result<Vec<(String, Experiment)>> {
        e.steps()
    }

    /// An assembly's episodes over its steps' evaluations, where the steps are evaluated, and
    /// the stages of a network over every step (`model: assembly`).
    fn combine(
        &self,
        whole: &Experiment,
        steps: &[SweepVariant<'_, Experiment>],
    ) -> Result<Vec<Instance>> {
        over_steps::combine(whole, steps)
    }

    fn kinds(&self) -> Vec<&'static str> {
        kinds::KINDS.iter().map(|k| k.name).collect()
    }

    fn findings(&self, kind: &str, out: &std::path::Path) -> Result<Vec<String>> {
        match kinds::by_name(kind).and_then(|k| k.findings) {
            Some(findings) => findings(out),
            None => Ok(Vec::new()),
        }
    }

    fn metrics(&self, kind: &str, out: &std::path::Path) -> Result<Vec<(String, String)>> {
        match kinds::by_name(kind).and_then(|k| k.metrics) {
            Some(metrics) => metrics(out),
            None => Ok(Vec::new()),
        }
    }

    fn stages(&self, e: &Experiment) -> Result<Vec<Instance>> {
        e.validate()?;
        let mut stages = Vec::new();
        if let Some(p) = &e.pretrain {
            stages.extend(pretrain::stages(e, p)?);
        }
        match e.assembly()? {
            Some(assembly) => stages.extend(part::stages(e, assembly)?),
            None if e.pretrain.is_some() => {}
            None => Err(Invalid::new(
                "",
                "the experiment has nothing to run: describe an assembly step (`part`, `pick`, \
                 `place`) or `pretrain`",
            ))?,
        }
        Ok(stages)
    }

    /// A sweep's report over every variant that has a report. A variant that is an assembly
    /// counts its steps as members, the step a swept value (`step`), and its episodes as one
    /// more member, the whole assembly.
    fn aggregates(&self, sweep: &[SweepVariant<'_, Experiment>]) -> Result<Vec<Instance>> {
        sweep::aggregates(sweep)
    }
}
