//! The closing loop's schema (`evaluate:`: the policy, the model variants, the sets) and its
//! middle stage: `evaluate` runs the robot check on each grasp that `policy` planned
//! (`stages::policy`); `report` (`stages::report`) writes the paper's tables from all of them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context as _, Result};
use parry3d_f64::math::Pose3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::PartSpec;
use super::render::RenderOutput;
use crate::artifact::Record;
use crate::dynamics::{DynamicsSpec, PartBody, Sample};
use crate::engine::stage::ALL_THREADS;
use crate::engine::{Context, Declared, Output, Produces, Stage, Upstream};
use crate::evaluate::{Evaluator, Frame, Rate, Rates, Summary, Trial, summarise};
use crate::grasp::gripper::Gripper;
use crate::grasp::sampler::SamplerConfig;
use crate::model::job::PlansOutput;
use crate::policy::spec::PolicySpec;
use crate::recording::{Recorder, Setup, TrialView};
use crate::render::frames::{Placement, read_gray_png};
use crate::render::noise::NoiseSpec;
use crate::report::Reference;
use crate::report::figure::{Canvas, DepthFrame, contact_sheet, trial_tile};
use crate::robot::collision::Arm;
use crate::robot::pick_place::{Motion, RobotSpec};
use crate::scene::{Obstacle, Scene, SceneSpec};
use crate::spec::FilePath;
use crate::spec::invalid::{Checked, expect};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "evaluate";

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
    const SHEET_COLUMNS: usize = 5;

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

/// `evaluate:` in the experiment: the policy, the model variants and the evaluation sets.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EvaluateSpec {
    #[serde(default)]
    pub policy: PolicySpec,
    /// Table rows, in order.
    pub models: Vec<ModelVariant>,
    /// One table each, in order.
    pub sets: Vec<EvalSet>,
    /// The physics of the dynamic criterion's simulation.
    #[serde(default)]
    pub dynamics: DynamicsSpec,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelVariant {
    /// Names the stages (`policy.<name>.<set>`); letters, digits, `-` and `_`.
    pub name: String,
    /// The row's label in the tables [default: the name]; `{part}` is the part's name (its
    /// mesh file's stem).
    #[serde(default)]
    pub title: Option<String>,
    pub model: ModelSource,
    /// The square (px) the model's training crops were cut at [default for `finetuned`: the
    /// build's `crop_size`; required for a model folder].
    #[serde(default)]
    pub crop_size: Option<usize>,
}

/// Which network plans: a model folder, this experiment's fine-tuned one (in an assembly, each
/// step's own), or in an assembly one network fine-tuned on every step's data together.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSource {
    Finetuned,
    Assembly,
    Folder(FilePath),
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EvalSet {
    /// Names the stages (`render.<name>`); letters, digits, `-` and `_`.
    pub name: String,
    /// The table's heading [default: the name]; `{frames}` is the set's frame count, `{part}`
    /// the part's name.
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

/// A title as the tables print it, `{frames}` (a set's frame count) and `{part}` (the part's
/// name) filled in, so that a file including another and changing them keeps its titles true.
pub fn expand_title(template: &str, frames: Option<u64>, part: &str) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else {
            return Err(format!("`{template}`: a `{{` without its `}}`"));
        };
        match (&rest[open + 1..open + close], frames) {
            ("part", _) => out.push_str(part),
            ("frames", Some(n)) => out.push_str(&n.to_string()),
            (name, _) => {
                let known = if frames.is_some() {
                    "`{frames}` (the set's frame count) and `{part}` (the part's name)"
                } else {
                    "`{part}` (the part's name)"
                };
                return Err(format!(
                    "`{{{name}}}` is not known here; a title may hold {known}"
                ));
            }
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// A name that can sit between the dots of a stage name.
pub fn check_name(path: &str, name: &str) -> Checked {
    expect(
        path,
        !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'),
        || format!("`{name}`: use letters, digits, `-` and `_` only (it names stage instances)"),
    )
}

/// `evaluation.json`: the set's rates and every frame's trial.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvaluationRecord {
    pub summary: Summary,
    pub trials: Vec<Trial>,
}

/// `evaluate.<model>.<set>`: the robot check on every planned grasp.
#[derive(Clone, Debug, Declared)]
pub struct EvaluateStage {
    /// The model variant and the set, by name: the recording's log lines say them.
    pub model: String,
    pub set: String,
    #[key(input, with = PartSpec::key_form)]
    pub part: PartSpec,
    pub gripper: Gripper,
    pub sampler: SamplerConfig,
    #[key(input, param)]
    pub place: SceneSpec,
    #[key(input, param)]
    pub robot: RobotSpec,
    /// The dynamic criterion's physics, its friction resolved to the task's.
    pub dynamics: DynamicsSpec,
    /// Criteria registered beyond the built-in ones when it was wired
    /// (`evaluate::criterion::register`), which the trials then hold too; absent (keys as
    /// before) without.
    #[key(absent_if = Vec::is_empty)]
    pub criteria: Vec<&'static str>,
    /// The set's frames, and the policy's grasp on each.
    #[key(input)]
    pub frames: Upstream<RenderOutput>,
    #[key(input)]
    pub plans: Upstream<PlansOutput>,
}

impl Produces for EvaluateStage {
    type Output = EvaluationOutput;
}

impl Stage for EvaluateStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn expected_seconds(&self) -> f64 {
        0.5
    }
    fn threads(&self) -> usize {
        // A trial per thread.
        ALL_THREADS
    }
    fn version(&self) -> u32 {
        // 2: two criteria (geometric, physical) per trial with causes; trial pictures.
        // 3: the chosen grasps' quality as mean, min and max.
        // 4: the trials' recording, trials.mcap (its log lines name the model and the set,
        //    which the key therefore covers).
        // 5: the plans of exact numerics.
        // 6: trial pictures zoomed twice, their verdicts spelt out; sheets 5 tiles wide.
        // 7: the dynamic criterion (each trial simulated with contacts, its bodies on their
        //    own topic of the recording); parry's math through libm.
        // 8: the simulation's second stabilization pass (a light part no longer creeps).
        8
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
        let part_body = PartBody::of(&solid).context("part")?;
        let evaluator = Evaluator {
            solid: &solid,
            gripper: &self.gripper,
            sampler: &self.sampler,
            robot: &self.robot,
            place: &place,
            dynamics: Some((&self.dynamics, &part_body)),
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
                boxes: scene_boxes(&place, &self.robot)?,
                source: format!("{} on {}", self.model, self.set),
            },
        )?;
        // Trials are independent (each simulation steps on one thread): judged on the stage's
        // threads, then drawn and recorded in frame order.
        let finished = AtomicU64::new(0);
        let progress = &*ctx;
        let total = record.frames.len() as u64;
        let judged: Vec<(Frame, (Trial, Motion, Vec<Sample>))> = record
            .frames
            .par_iter()
            .map(|f| {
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
                let judged = evaluator
                    .trial(&frame)
                    .with_context(|| format!("frame {}", f.index))?;
                progress.progress(finished.fetch_add(1, Ordering::Relaxed) + 1, total);
                Ok((frame, judged))
            })
            .collect::<Result<_>>()?;
        let mut recording_time = std::time::Duration::ZERO;
        let mut trials = Vec::with_capacity(judged.len());
        let mut tiles = Vec::with_capacity(judged.len());
        for (frame, (trial, motion, simulated)) in judged {
            ctx.log(format!("frame {}: {}", frame.index, trial.describe()));
            let (depth, shape) = frames.depth(frame.index)?;
            let (mask, _) = read_gray_png(&frames.mask_path(frame.index))?;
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
                simulated: &simulated,
                depth: &depth,
                shape,
                t_world_camera: frame.t_world_camera,
                t_world_object: frame.t_world_object,
            })?;
            recording_time += started.elapsed();
            trials.push(trial);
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
        for (criterion, r) in &summary.rates {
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

/// The boxes a recording draws: the place scene's (the table, the platform, the fixture)
/// and the robot's obstacles, such as the camera's body.
fn scene_boxes(place: &Scene, robot: &RobotSpec) -> Result<Vec<Obstacle>> {
    let mut all = place.obstacles.clone();
    for o in &robot.obstacles {
        all.push(o.obstacle()?);
    }
    Ok(all)
}

/// What `show` says of an evaluation artifact.
pub fn findings(out: &Path) -> Result<Vec<String>> {
    let s = EvaluationOutput::at(out).record()?.summary;
    let width = s.criteria().map(|c| c.name().len()).max().unwrap_or(0);
    let mut lines: Vec<String> = s
        .rates
        .iter()
        .map(|(c, r)| {
            format!(
                "{:<width$} {}",
                format!("{}:", c.name()),
                rates(r),
                width = width + 1
            )
        })
        .collect();
    if let Some(q) = s.quality {
        lines.push(format!(
            "quality of the chosen grasps: mean {:.3}, {:.3} to {:.3}",
            q.mean, q.min, q.max
        ));
    }
    Ok(lines)
}

fn rates(r: &Rates) -> String {
    let one = |name: &str, rate: &Rate| {
        format!(
            "{name} {:.2} ({}/{}, 95% [{:.2}, {:.2}])",
            rate.rate, rate.successes, rate.trials, rate.ci95[0], rate.ci95[1]
        )
    };
    format!(
        "{}, {}, {}",
        one("task", &r.task),
        one("pick", &r.pick),
        one("place", &r.place)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_title_states_the_settings_it_is_given() {
        let set = |t| expand_title(t, Some(2), "my-part");
        assert_eq!(
            set("A camera ({frames} frames)").unwrap(),
            "A camera (2 frames)"
        );
        assert_eq!(set("Fine-tuned ({part})").unwrap(), "Fine-tuned (my-part)");
        assert_eq!(set("no braces").unwrap(), "no braces");
        assert!(
            set("({frame} frames)")
                .unwrap_err()
                .contains("`{frame}` is not known")
        );
        assert!(set("({frames frames)").unwrap_err().contains("without its"));
        let model = expand_title("({frames})", None, "p").unwrap_err();
        assert!(model.contains("may hold `{part}`"), "{model}");
    }
}
