//! The closing loop: per model variant and evaluation set, `policy` plans a grasp on each
//! unseen frame (in the libtorch worker), `evaluate` runs the robot check on it, and `report`
//! writes the paper's tables from all of them.

use std::path::Path;

use anyhow::{Context as _, Result, bail};
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

use super::render::RenderOutput;
use super::worker::run_job;
use super::{PartParams, PartSpec, to_params};
use crate::artifact::{Record, write_json};
use crate::engine::{Context, Input, Stage};
use crate::evaluate::{Evaluator, Frame, Summary, Trial, summarise};
use crate::grasp::gripper::Gripper;
use crate::grasp::sampler::SamplerConfig;
use crate::model::job::{FrameFiles, PlanJob, PlansOutput, TrainedOutput};
use crate::model::net::{META_FILE, WEIGHTS_FILE};
use crate::policy::cem::PolicySpec;
use crate::render::frames::Placement;
use crate::render::noise::NoiseSpec;
use crate::report::{self, Table};
use crate::robot::pick_place::RobotSpec;
use crate::scene::SceneSpec;
use crate::spec::FilePath;

/// The evaluate stage's output folder: `evaluation.json`.
pub struct EvaluationOutput<'a> {
    dir: &'a Path,
}

impl<'a> EvaluationOutput<'a> {
    const RECORD: Record<EvaluationRecord> = Record::new(
        "evaluation.json",
        "an evaluation file of the evaluate stage",
    );

    pub fn at(dir: &'a Path) -> Self {
        EvaluationOutput { dir }
    }

    /// The set's rates and every frame's trial.
    pub fn record(&self) -> Result<EvaluationRecord> {
        Self::RECORD.read(self.dir)
    }
}

/// The report's output folder, which the CLI copies to `reports/<experiment>/` as it is:
/// `tables.md`, `tables.csv` and `summary.json`.
struct ReportOutput;

impl ReportOutput {
    const TABLES_MD: &'static str = "tables.md";
    const TABLES_CSV: &'static str = "tables.csv";
    const SUMMARY: &'static str = "summary.json";
}

/// `evaluate:` in the experiment: the policy, the model variants and the evaluation sets.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluateSpec {
    #[serde(default, deserialize_with = "policy")]
    pub policy: PolicySpec,
    /// Table rows, in order.
    pub models: Vec<ModelVariant>,
    /// One table each, in order.
    pub sets: Vec<EvalSet>,
}

fn policy<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PolicySpec, D::Error> {
    let spec = PolicySpec::deserialize(d)?;
    spec.validate()
        .map_err(|e| serde::de::Error::custom(format!("{e:#}")))?;
    Ok(spec)
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelVariant {
    /// Names the stages (`policy.<name>.<set>`); letters, digits, `-` and `_`.
    pub name: String,
    /// The row's label in the tables [default: the name].
    #[serde(default)]
    pub title: Option<String>,
    pub model: ModelSource,
    /// The square (px) the model's training crops were cut at [default for `finetuned`: the
    /// build's `crop_size`; required for a model folder].
    #[serde(default)]
    pub crop_size: Option<usize>,
}

/// Which network plans: a model folder, or this experiment's fine-tuned one.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSource {
    Finetuned,
    Folder(FilePath),
}

/// Where a policy's network comes from, as the wiring resolved it.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyModel {
    /// The stage instance that trained it; its output folder holds the model folder.
    Task(String),
    /// A model folder, entering by content.
    Folder(FilePath),
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSet {
    /// Names the stages (`render.<name>`); letters, digits, `-` and `_`.
    pub name: String,
    /// The table's heading [default: the name].
    #[serde(default)]
    pub title: Option<String>,
    /// A camera setup in `cameras`.
    pub camera: String,
    pub frames: u64,
    /// Frames are seeded by index: this range must not meet the training frames'.
    pub first_frame: u64,
    /// [default: `render.placement`]
    #[serde(default)]
    pub placement: Option<Placement>,
    /// [default: `render.noise`]
    #[serde(default)]
    pub noise: Option<NoiseSpec>,
}

/// A name that can sit between the dots of a stage name.
pub fn check_name(what: &str, name: &str) -> Result<()> {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        bail!("{what} `{name}`: use letters, digits, `-` and `_` only");
    }
    Ok(())
}

/// What a policy stage's key covers; the model enters as an input.
#[derive(Serialize)]
struct PolicyParams<'a> {
    seed: u64,
    policy: &'a PolicySpec,
    crop_size: usize,
}

/// `policy.<model>.<set>`: a grasp planned on every frame of the set by the model.
pub struct PolicyStage {
    pub seed: u64,
    pub policy: PolicySpec,
    pub crop_size: usize,
    pub model: PolicyModel,
    pub frames_task: String,
}

impl Stage for PolicyStage {
    fn kind(&self) -> &'static str {
        "policy"
    }
    fn version(&self) -> u32 {
        // 2: LRN as a banded 1x1 convolution; mixture fallbacks, counted in plans.json.
        2
    }
    fn params(&self) -> Json {
        to_params(&PolicyParams {
            seed: self.seed,
            policy: &self.policy,
            crop_size: self.crop_size,
        })
    }
    fn inputs(&self) -> Vec<Input> {
        let mut inputs = vec![Input::task("frames", &self.frames_task)];
        match &self.model {
            PolicyModel::Task(task) => inputs.push(Input::task("model", task)),
            // By content: moving the folder reruns nothing.
            PolicyModel::Folder(dir) => inputs.extend([
                Input::file("model.meta", dir.as_path().join(META_FILE)),
                Input::file("model.weights", dir.as_path().join(WEIGHTS_FILE)),
            ]),
        }
        inputs
    }
    fn outputs(&self) -> Vec<String> {
        PlansOutput::declared()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let frames = RenderOutput::at(ctx.input("frames")?);
        let record = frames.record()?;
        let model = match &self.model {
            PolicyModel::Task(_) => TrainedOutput::at(ctx.input("model")?).model(),
            PolicyModel::Folder(_) => ctx
                .input("model.meta")?
                .parent()
                .context("the model file has no folder")?
                .to_path_buf(),
        };
        let job = PlanJob {
            model,
            intrinsics: record.intrinsics,
            frames: record
                .frames
                .iter()
                .map(|f| FrameFiles {
                    index: f.index,
                    depth: frames.depth_path(f.index),
                    mask: frames.mask_path(f.index),
                })
                .collect(),
            crop_size: self.crop_size,
            policy: self.policy.clone(),
            seed: self.seed,
            out: ctx.out_dir().to_path_buf(),
        };
        run_job(ctx, "plan", &job)
    }
}

/// `evaluation.json`: the set's rates and every frame's trial.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvaluationRecord {
    pub summary: Summary,
    pub trials: Vec<Trial>,
}

/// `evaluate.<model>.<set>`: the robot check on every planned grasp.
#[derive(Clone, Debug)]
pub struct EvaluateStage {
    pub part: PartSpec,
    pub gripper: Gripper,
    pub sampler: SamplerConfig,
    pub place: SceneSpec,
    pub robot: RobotSpec,
    pub frames_task: String,
    pub policy_task: String,
}

/// What an evaluate stage's key covers.
#[derive(Serialize)]
struct EvaluateParams<'a> {
    part: PartParams<'a>,
    gripper: &'a Gripper,
    sampler: &'a SamplerConfig,
    place: &'a SceneSpec,
    robot: &'a RobotSpec,
}

impl Stage for EvaluateStage {
    fn kind(&self) -> &'static str {
        "evaluate"
    }
    fn version(&self) -> u32 {
        1
    }
    fn params(&self) -> Json {
        to_params(&EvaluateParams {
            part: self.part.params(),
            gripper: &self.gripper,
            sampler: &self.sampler,
            place: &self.place,
            robot: &self.robot,
        })
    }
    fn inputs(&self) -> Vec<Input> {
        let mut inputs = vec![
            Input::task("frames", &self.frames_task),
            Input::task("plans", &self.policy_task),
        ];
        inputs.extend(self.part.mesh_input());
        inputs
    }
    fn outputs(&self) -> Vec<String> {
        vec![EvaluationOutput::RECORD.declared()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let record = RenderOutput::at(ctx.input("frames")?).record()?;
        let plans = PlansOutput::at(ctx.input("plans")?).plans()?;
        let solid = self.part.solid().context("part")?;
        let place = self.place.build(&solid).context("place scene")?;
        let evaluator = Evaluator {
            solid: &solid,
            gripper: &self.gripper,
            sampler: &self.sampler,
            robot: &self.robot,
            place: &place,
        };
        let mut trials = Vec::with_capacity(record.frames.len());
        for (done, f) in record.frames.iter().enumerate() {
            let planned = plans
                .frames
                .iter()
                .find(|p| p.frame == f.index)
                .with_context(|| format!("the plans have no frame {}", f.index))?;
            let plan = match (&planned.plan, &planned.t_camera_grasp) {
                (Some(p), Some(t)) => Some((p, Pose3::from(t))),
                _ => None,
            };
            let trial = evaluator.trial(&Frame {
                index: f.index,
                t_world_camera: Pose3::from(&f.camera_pose),
                t_world_object: Pose3::from(&f.object_pose),
                plan,
            })?;
            ctx.log(format!(
                "frame {}: pick {} place {} {}",
                f.index,
                trial.pick,
                trial.place,
                trial.reason.as_deref().unwrap_or("")
            ));
            trials.push(trial);
            ctx.progress(done as u64 + 1, record.frames.len() as u64);
        }
        let summary = summarise(&trials);
        ctx.log(format!(
            "task {}/{}, pick {}/{}, place {}/{}",
            summary.task.successes,
            summary.task.trials,
            summary.pick.successes,
            summary.pick.trials,
            summary.place.successes,
            summary.place.trials
        ));
        EvaluationOutput::RECORD.write(ctx.out_dir(), &EvaluationRecord { summary, trials })
    }
}

/// A row or a table: its stage-name part and its title.
#[derive(Clone, Debug, Serialize)]
pub struct Titled {
    pub name: String,
    pub title: String,
}

/// `report`: the tables, one per evaluation set with a row per model; the CLI copies them to
/// `reports/<experiment>/`.
#[derive(Clone, Debug)]
pub struct ReportStage {
    pub models: Vec<Titled>,
    pub sets: Vec<Titled>,
    /// The evaluate stage instance of a model and a set.
    pub evaluation_task: fn(model: &str, set: &str) -> String,
}

/// What a report stage's key covers.
#[derive(Serialize)]
struct ReportParams<'a> {
    models: &'a [Titled],
    sets: &'a [Titled],
}

impl ReportStage {
    fn role(model: &str, set: &str) -> String {
        format!("{model}.{set}")
    }
}

impl Stage for ReportStage {
    fn kind(&self) -> &'static str {
        "report"
    }
    fn version(&self) -> u32 {
        1
    }
    fn params(&self) -> Json {
        to_params(&ReportParams {
            models: &self.models,
            sets: &self.sets,
        })
    }
    fn inputs(&self) -> Vec<Input> {
        self.sets
            .iter()
            .flat_map(|s| {
                self.models.iter().map(move |m| {
                    Input::task(
                        &Self::role(&m.name, &s.name),
                        &(self.evaluation_task)(&m.name, &s.name),
                    )
                })
            })
            .collect()
    }
    fn outputs(&self) -> Vec<String> {
        [
            ReportOutput::TABLES_MD,
            ReportOutput::TABLES_CSV,
            ReportOutput::SUMMARY,
        ]
        .map(String::from)
        .to_vec()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let mut summaries = Vec::new();
        for s in &self.sets {
            for m in &self.models {
                let dir = ctx.input(&Self::role(&m.name, &s.name))?;
                let record = EvaluationOutput::at(dir).record()?;
                summaries.push((s, m, record.summary));
            }
        }
        let tables: Vec<Table> = self
            .sets
            .iter()
            .map(|s| Table {
                title: &s.title,
                rows: summaries
                    .iter()
                    .filter(|(set, _, _)| set.name == s.name)
                    .map(|(_, m, summary)| (m.title.as_str(), summary))
                    .collect(),
            })
            .collect();
        let out = ctx.out_dir();
        std::fs::write(out.join(ReportOutput::TABLES_MD), report::markdown(&tables))?;
        std::fs::write(out.join(ReportOutput::TABLES_CSV), report::csv(&tables))?;
        let json: Vec<Json> = summaries
            .iter()
            .map(|(s, m, summary)| json!({ "set": s.name, "model": m.name, "summary": summary }))
            .collect();
        write_json(&out.join(ReportOutput::SUMMARY), &json)
    }
}
