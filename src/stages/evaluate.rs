//! The closing loop: per model variant and evaluation set, `policy` plans a grasp on each
//! unseen frame (in the libtorch worker), `evaluate` runs the robot check on it, and `report`
//! writes the paper's tables from all of them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::render::RenderOutput;
use super::worker::run_job;
use super::{PartParams, PartSpec, to_params};
use crate::artifact::Record;
use crate::engine::{Context, Input, Output, Produces, Reservation, Stage, Upstream};
use crate::evaluate::{Criterion, Evaluator, Frame, Summary, Trial, summarise};
use crate::grasp::gripper::Gripper;
use crate::grasp::sampler::SamplerConfig;
use crate::model::job::{FrameFiles, PlanJob, PlansOutput, TrainedOutput};
use crate::model::net::{META_FILE, WEIGHTS_FILE};
use crate::model::numerics::Numerics;
use crate::policy::cem::PolicySpec;
use crate::policy::sampler::{self, DepthView};
use crate::policy::{Approach, ImageGrasp};
use crate::recording::{Recorder, Setup, TrialView};
use crate::render::frames::{Placement, read_gray_png};
use crate::render::noise::NoiseSpec;
use crate::report::figure::{Canvas, DepthFrame, contact_sheet, trial_tile};
use crate::report::{self, Reference, Row, Table};
use crate::robot::collision::Arm;
use crate::robot::pick_place::RobotSpec;
use crate::scene::{BoxSpec, Obstacle, Scene, SceneSpec};
use crate::spec::FilePath;

/// The evaluate stage's output folder: `evaluation.json`, a picture of each trial
/// (`trials/frame_NNNNN.png`), their contact sheet (`sheet.png`) and their recording
/// (`trials.mcap`).
pub struct EvaluationOutput {
    dir: PathBuf,
}

impl Output for EvaluationOutput {
    fn at(dir: &Path) -> Self {
        EvaluationOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl EvaluationOutput {
    const RECORD: Record<EvaluationRecord> = Record::new(
        "evaluation.json",
        "an evaluation file of the evaluate stage",
    );
    const TRIALS: &'static str = "trials";
    const SHEET: &'static str = "sheet.png";
    const RECORDING: &'static str = "trials.mcap";
    /// Tiles per row of the contact sheet: two rows for the paper's 20 frames.
    const SHEET_COLUMNS: usize = 10;

    fn declared() -> Vec<String> {
        vec![
            Self::RECORD.declared(),
            Self::SHEET.to_string(),
            Self::RECORDING.to_string(),
        ]
    }

    /// The trials' MCAP recording.
    pub fn recording(&self) -> PathBuf {
        self.dir.join(Self::RECORDING)
    }

    /// The set's rates and every frame's trial.
    pub fn record(&self) -> Result<EvaluationRecord> {
        Self::RECORD.read(&self.dir)
    }

    /// The contact sheet of the set's trials.
    pub fn sheet(&self) -> PathBuf {
        self.dir.join(Self::SHEET)
    }

    pub fn trial_picture(&self, frame: u64) -> PathBuf {
        self.dir
            .join(Self::TRIALS)
            .join(format!("frame_{frame:05}.png"))
    }

    fn write(&self, record: &EvaluationRecord, tiles: &[Canvas]) -> Result<()> {
        std::fs::create_dir_all(self.dir.join(Self::TRIALS))?;
        for (trial, tile) in record.trials.iter().zip(tiles) {
            tile.write_png(&self.trial_picture(trial.frame))?;
        }
        contact_sheet(tiles, Self::SHEET_COLUMNS).write_png(&self.sheet())?;
        Self::RECORD.write(&self.dir, record)
    }
}

/// The report's output folder, which the CLI copies to `reports/<experiment>/` as it is:
/// `tables.md`, `tables.csv`, `summary.json`, each set's contact sheets under `sheets/` and
/// its recordings under `recordings/`.
pub struct ReportOutput {
    dir: PathBuf,
}

impl Output for ReportOutput {
    fn at(dir: &Path) -> Self {
        ReportOutput {
            dir: dir.to_path_buf(),
        }
    }
}

/// One table row of `summary.json`: a model on a set.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SummaryEntry {
    pub model: String,
    pub model_title: String,
    pub set: String,
    pub set_title: String,
    pub summary: Summary,
}

impl ReportOutput {
    const TABLES_MD: &'static str = "tables.md";
    const TABLES_CSV: &'static str = "tables.csv";
    const SUMMARY: Record<Vec<SummaryEntry>> =
        Record::new("summary.json", "the summary of a report stage");
    const SHEETS: &'static str = "sheets";
    const RECORDINGS: &'static str = "recordings";

    /// Every model's summary on every set, in the tables' order.
    pub fn summaries(&self) -> Result<Vec<SummaryEntry>> {
        Self::SUMMARY.read(&self.dir)
    }

    /// The contact sheet of a model on a set.
    pub fn sheet_file(&self, model: &str, set: &str) -> PathBuf {
        self.dir.join(Self::sheet(model, set))
    }

    /// A contact sheet's path relative to the tables.
    fn sheet(model: &str, set: &str) -> String {
        format!("{}/{model}.{set}.png", Self::SHEETS)
    }

    /// The recording of a model's trials on a set.
    pub fn recording_file(&self, model: &str, set: &str) -> PathBuf {
        self.dir.join(Self::recording(model, set))
    }

    fn recording(model: &str, set: &str) -> String {
        format!("{}/{model}.{set}.mcap", Self::RECORDINGS)
    }
}

/// `evaluate:` in the experiment: the policy, the model variants and the evaluation sets.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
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

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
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
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSource {
    Finetuned,
    Folder(FilePath),
}

/// Where a policy's network comes from, as the wiring resolved it.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyModel {
    /// The stage instance that trained it; its output folder holds the model folder.
    Trained(Upstream<TrainedOutput>),
    /// A model folder, entering by content.
    Folder(FilePath),
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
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
    /// The paper's rates on this set by model name, printed beside ours.
    #[serde(default)]
    pub paper: BTreeMap<String, Reference>,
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
    numerics: Numerics,
}

/// `policy.<model>.<set>`: a grasp planned on every frame of the set by the model.
pub struct PolicyStage {
    pub seed: u64,
    pub policy: PolicySpec,
    pub numerics: Numerics,
    pub crop_size: usize,
    pub model: PolicyModel,
    /// The set's frames it plans on.
    pub images: Upstream<RenderOutput>,
    /// How many frames the set has, for the scheduler's estimate (not a parameter: the
    /// frames come in as the input).
    pub frames: u64,
    /// The training frames, whose valid grasps set the search's depths (`depth_range:
    /// training`).
    pub training: Option<Upstream<RenderOutput>>,
}

impl Produces for PolicyStage {
    type Output = PlansOutput;
}

impl Stage for PolicyStage {
    fn kind(&self) -> &'static str {
        "policy"
    }
    fn threads(&self) -> usize {
        self.numerics.threads
    }
    fn reservation(&self) -> Reservation {
        super::PLANNING
    }
    fn expected_seconds(&self) -> f64 {
        // About 2.5 s per frame with the peg's search on 2 cores.
        2.5 * self.frames as f64
    }
    fn version(&self) -> u32 {
        // 2: LRN as a banded 1x1 convolution; mixture fallbacks, counted in plans.json.
        // 3: the same code; bumped with finetune 3, whose models it plans with, so that
        //    tests/digests.rs sees every changed output under a new version.
        // 4: exact numerics (ISAs and threads pinned, oneDNN's fully connected layers).
        4
    }
    fn params(&self) -> Json {
        to_params(&PolicyParams {
            seed: self.seed,
            policy: &self.policy,
            crop_size: self.crop_size,
            numerics: self.numerics,
        })
    }
    fn inputs(&self) -> Vec<Input> {
        let mut inputs = vec![self.images.input()];
        match &self.model {
            PolicyModel::Trained(model) => inputs.push(model.input()),
            // By content: moving the folder reruns nothing.
            PolicyModel::Folder(dir) => inputs.extend([
                Input::file("model.meta", dir.as_path().join(META_FILE)),
                Input::file("model.weights", dir.as_path().join(WEIGHTS_FILE)),
            ]),
        }
        inputs.extend(self.training.as_ref().map(Upstream::input));
        inputs
    }
    fn outputs(&self) -> Vec<String> {
        PlansOutput::declared()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let mut policy = self.policy.clone();
        if let Some(training) = &self.training {
            let range =
                training_depth_offsets(&ctx.read(training)?, policy.sampler.gripper_width_m)?;
            ctx.log(format!(
                "depth_range: training: TCP {:.1} to {:.1} mm under the nearest surface on the \
                 jaw line, from the training frames' valid grasps",
                range[0] * 1e3,
                range[1] * 1e3
            ));
            policy.sampler.depth_offsets_m = range;
        }
        let frames = ctx.read(&self.images)?;
        let record = frames.record()?;
        let model = match &self.model {
            PolicyModel::Trained(model) => ctx.read(model)?.model(),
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
                    t_world_camera: (self.policy.approach == Approach::TableNormal)
                        .then_some(f.camera_pose),
                })
                .collect(),
            crop_size: self.crop_size,
            policy,
            numerics: self.numerics,
            seed: self.seed,
            out: ctx.out_dir().to_path_buf(),
        };
        run_job(ctx, "plan", &job)
    }
}

/// The lowest and highest TCP offset under the nearest surface that the training frames'
/// valid grasps show, measured as the policy's sampler measures its own.
pub fn training_depth_offsets(training: &RenderOutput, gripper_width_m: f64) -> Result<[f64; 2]> {
    let record = training.record()?;
    let mut offsets = Vec::new();
    for f in &record.frames {
        let grasps: Vec<ImageGrasp> = f
            .grasps
            .iter()
            .filter(|g| g.valid)
            .map(|g| ImageGrasp::new(g.u, g.v, g.angle, g.depth))
            .collect();
        if grasps.is_empty() {
            continue;
        }
        let (depth, [height, width]) = training.depth(f.index)?;
        let mask = training.part_mask(f.index)?;
        let view = DepthView {
            width,
            height,
            depth: &depth,
            mask: Some(&mask),
        };
        offsets.extend(sampler::depth_offsets(
            &view,
            &record.intrinsics,
            gripper_width_m,
            &grasps,
        ));
    }
    sampler::offset_range(&offsets).context(
        "evaluate.policy.depth_range: training: the training frames show no valid grasp to \
         take the depths from; label some grasps valid, or use `depth_range: sampler`",
    )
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
    /// The model variant and the set, by name: the recording's log lines say them.
    pub model: String,
    pub set: String,
    pub part: PartSpec,
    pub gripper: Gripper,
    pub sampler: SamplerConfig,
    pub place: SceneSpec,
    pub robot: RobotSpec,
    /// The set's frames, and the policy's grasp on each.
    pub frames: Upstream<RenderOutput>,
    pub plans: Upstream<PlansOutput>,
}

/// What an evaluate stage's key covers.
#[derive(Serialize)]
struct EvaluateParams<'a> {
    model: &'a str,
    set: &'a str,
    part: PartParams<'a>,
    gripper: &'a Gripper,
    sampler: &'a SamplerConfig,
    place: &'a SceneSpec,
    robot: &'a RobotSpec,
}

impl Produces for EvaluateStage {
    type Output = EvaluationOutput;
}

impl Stage for EvaluateStage {
    fn kind(&self) -> &'static str {
        "evaluate"
    }
    fn expected_seconds(&self) -> f64 {
        0.5
    }
    fn version(&self) -> u32 {
        // 2: two criteria (geometric, physical) per trial with causes; trial pictures.
        // 3: the chosen grasps' quality as mean, min and max.
        // 4: the trials' recording, trials.mcap (its log lines name the model and the set,
        //    which the key therefore covers).
        // 5: the plans of exact numerics.
        5
    }
    fn params(&self) -> Json {
        to_params(&EvaluateParams {
            model: &self.model,
            set: &self.set,
            part: self.part.params(),
            gripper: &self.gripper,
            sampler: &self.sampler,
            place: &self.place,
            robot: &self.robot,
        })
    }
    fn inputs(&self) -> Vec<Input> {
        let mut inputs = vec![self.frames.input(), self.plans.input()];
        inputs.extend(self.part.mesh_input());
        inputs
    }
    fn outputs(&self) -> Vec<String> {
        EvaluationOutput::declared()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let frames = ctx.read(&self.frames)?;
        let record = frames.record()?;
        let plans = ctx.read(&self.plans)?.plans()?;
        let solid = self.part.solid().context("part")?;
        let place = self.place.build(&solid).context("place scene")?;
        let evaluator = Evaluator {
            solid: &solid,
            gripper: &self.gripper,
            sampler: &self.sampler,
            robot: &self.robot,
            place: &place,
        };
        let arm = Arm::new(self.robot.base.to_pose(), self.robot.margin);
        let out_dir = ctx.out_dir().to_path_buf();
        let out = EvaluationOutput::at(&out_dir);
        let mut recorder = Recorder::create(
            &out.recording(),
            Setup {
                intrinsics: &record.intrinsics,
                solid: &solid,
                gripper: &self.gripper,
                arm: &arm,
                boxes: scene_boxes(&place, &self.robot),
                source: format!("{} on {}", self.model, self.set),
            },
        )?;
        let mut recording_time = std::time::Duration::ZERO;
        let mut trials = Vec::with_capacity(record.frames.len());
        let mut tiles = Vec::with_capacity(record.frames.len());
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
            let frame = Frame {
                index: f.index,
                t_world_camera: Pose3::from(&f.camera_pose),
                t_world_object: Pose3::from(&f.object_pose),
                plan,
            };
            let (trial, motion) = evaluator.trial(&frame)?;
            ctx.log(format!("frame {}: {}", f.index, trial.describe()));
            let (depth, shape) = frames.depth(f.index)?;
            let (mask, _) = read_gray_png(&frames.mask_path(f.index))?;
            let depth_frame = DepthFrame {
                depth: &depth,
                shape,
                mask: &mask,
                intrinsics: &record.intrinsics,
            };
            tiles.push(trial_tile(&depth_frame, &trial, self.gripper.opening));
            let started = std::time::Instant::now();
            recorder.record(&TrialView {
                trial: &trial,
                motion: &motion,
                depth: &depth,
                shape,
                t_world_camera: frame.t_world_camera,
                t_world_object: frame.t_world_object,
            })?;
            recording_time += started.elapsed();
            trials.push(trial);
            ctx.progress(done as u64 + 1, record.frames.len() as u64);
        }
        let started = std::time::Instant::now();
        recorder.finish()?;
        recording_time += started.elapsed();
        let bytes = std::fs::metadata(out.recording())?.len();
        ctx.log(format!(
            "recording: {} trials, {:.1} MB, written in {:.2} s",
            trials.len(),
            bytes as f64 / 1e6,
            recording_time.as_secs_f64()
        ));
        let summary = summarise(&trials);
        for criterion in Criterion::ALL {
            let r = summary.rates(criterion);
            ctx.log(format!(
                "{}: task {}/{}, pick {}/{}, place {}/{}",
                criterion.name(),
                r.task.successes,
                r.task.trials,
                r.pick.successes,
                r.pick.trials,
                r.place.successes,
                r.place.trials
            ));
        }
        out.write(&EvaluationRecord { summary, trials }, &tiles)
    }
}

/// A stored file under a second name: a hard link, since the store never changes a file in
/// place (recordings run to megabytes); a copy across file systems.
fn link_or_copy(from: &Path, to: &Path) -> Result<()> {
    if std::fs::hard_link(from, to).is_err() {
        std::fs::copy(from, to).with_context(|| format!("copying {}", from.display()))?;
    }
    Ok(())
}

/// The boxes a recording draws: the place scene's (the table, the platform, the fixture)
/// and the robot's obstacles, such as the camera's body.
fn scene_boxes(place: &Scene, robot: &RobotSpec) -> Vec<Obstacle> {
    let robot = robot.obstacles.iter().map(BoxSpec::obstacle);
    place.obstacles.iter().cloned().chain(robot).collect()
}

/// A row or a table: its stage-name part and its title.
#[derive(Clone, Debug, Serialize)]
pub struct Titled {
    pub name: String,
    pub title: String,
}

/// A table of the report: its set, and the paper's rates by model name.
#[derive(Clone, Debug, Serialize)]
pub struct ReportSet {
    #[serde(flatten)]
    pub set: Titled,
    /// Left out when empty, as it was before the paper's numbers were printed.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub paper: BTreeMap<String, Reference>,
}

/// `report`: the tables, one per evaluation set with a row per model; the CLI copies them to
/// `reports/<experiment>/`.
#[derive(Clone, Debug)]
pub struct ReportStage {
    pub models: Vec<Titled>,
    pub sets: Vec<ReportSet>,
    /// The evaluate stage instance of a model and a set.
    pub evaluation_task: fn(model: &str, set: &str) -> String,
}

/// What a report stage's key covers.
#[derive(Serialize)]
struct ReportParams<'a> {
    models: &'a [Titled],
    sets: &'a [ReportSet],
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
    fn expected_seconds(&self) -> f64 {
        0.1
    }
    fn version(&self) -> u32 {
        // 2: both criteria, the paper's numbers, the failures by cause, the contact sheets.
        // 3: the chosen grasps' quality per model.
        // 4: the titles of models and sets in summary.json, for the sweep report.
        // 5: the evaluations' recordings.
        // 6: the rates of exact numerics.
        6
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
                        &Self::role(&m.name, &s.set.name),
                        &(self.evaluation_task)(&m.name, &s.set.name),
                    )
                })
            })
            .collect()
    }
    fn outputs(&self) -> Vec<String> {
        let tables = [
            ReportOutput::TABLES_MD.to_string(),
            ReportOutput::TABLES_CSV.to_string(),
            ReportOutput::SUMMARY.declared(),
        ];
        let per_evaluation = self.sets.iter().flat_map(|s| {
            self.models.iter().flat_map(|m| {
                [
                    ReportOutput::sheet(&m.name, &s.set.name),
                    ReportOutput::recording(&m.name, &s.set.name),
                ]
            })
        });
        tables.into_iter().chain(per_evaluation).collect()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let out = ctx.out_dir().to_path_buf();
        std::fs::create_dir_all(out.join(ReportOutput::SHEETS))?;
        std::fs::create_dir_all(out.join(ReportOutput::RECORDINGS))?;
        let mut summaries = Vec::new();
        for s in &self.sets {
            for m in &self.models {
                let evaluation =
                    EvaluationOutput::at(ctx.input(&Self::role(&m.name, &s.set.name))?);
                let sheet = ReportOutput::sheet(&m.name, &s.set.name);
                std::fs::copy(evaluation.sheet(), out.join(&sheet))
                    .with_context(|| format!("copying {}", evaluation.sheet().display()))?;
                let recording = out.join(ReportOutput::recording(&m.name, &s.set.name));
                link_or_copy(&evaluation.recording(), &recording)?;
                summaries.push((s, m, evaluation.record()?.summary, sheet));
            }
        }
        let tables: Vec<Table> = self
            .sets
            .iter()
            .map(|s| Table {
                title: &s.set.title,
                rows: summaries
                    .iter()
                    .filter(|(set, ..)| set.set.name == s.set.name)
                    .map(|(_, m, summary, sheet)| Row {
                        model: &m.title,
                        summary,
                        paper: s.paper.get(&m.name),
                        sheet: Some(sheet.clone()),
                    })
                    .collect(),
            })
            .collect();
        std::fs::write(out.join(ReportOutput::TABLES_MD), report::markdown(&tables))?;
        std::fs::write(out.join(ReportOutput::TABLES_CSV), report::csv(&tables))?;
        let entries: Vec<SummaryEntry> = summaries
            .into_iter()
            .map(|(s, m, summary, _)| SummaryEntry {
                model: m.name.clone(),
                model_title: m.title.clone(),
                set: s.set.name.clone(),
                set_title: s.set.title.clone(),
                summary,
            })
            .collect();
        ReportOutput::SUMMARY.write(&out, &entries)
    }
}
