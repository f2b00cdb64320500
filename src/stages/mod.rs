//! The paper's pipeline: the typed experiment and the stage adapters that turn it into tasks.
//!
//! Each stage is a thin adapter between the engine and one domain module: `sample` (twice,
//! for the pick and the place scene), `label`, `render`, `build`, `finetune` (which runs in
//! the libtorch worker process), and per model variant and evaluation set `render.<set>`,
//! `policy.<model>.<set>` (the worker again) and `evaluate.<model>.<set>`, gathered by
//! `report`.

mod assembly;
mod build;
mod checks;
mod corpus;
mod cost;
mod episodes;
mod evaluate;
mod finetune;
mod isolation;
pub mod kinds;
mod label;
mod policy;
mod render;
mod report;
mod sample;
mod sweep;
mod train;
mod wiring;
mod worker;

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use crate::dataset::crop::check_crop;
use crate::dynamics::DynamicsSpec;
use crate::engine::{Input, Inputs, Reservation};
use crate::grasp::correspond::Tolerance;
use crate::grasp::gripper::Gripper;
use crate::grasp::sampler::SamplerConfig;
use crate::model::net::{META_FILE, WEIGHTS_FILE};
use crate::render::camera::{ExtrinsicsSpec, IntrinsicsSpec};
use crate::render::frames::{CameraJitter, Placement};
use crate::render::noise::NoiseSpec;
use crate::robot::pick_place::RobotSpec;
use crate::scene::mesh::{self, MeshSpec};
use crate::scene::{ObstacleSpec, Part, PoseSpec, Resting, SceneSpec, Solid};
use crate::spec::invalid::{Checked, Invalid, at_least, expect, lengths};

pub use assembly::{AssemblyPart, AssemblySpec, CadExport};
pub use build::{
    BuildOutput, BuildRecord, BuildSpec, BuildStage, DatapointLabels, DepthSpec, HoldCheck,
    MergeStage,
};
pub use corpus::{CorpusOutput, CorpusRecord, CorpusStage};
pub use episodes::{EpisodesEntry, EpisodesOutput, EpisodesStage};
pub use evaluate::{
    EvalSet, EvaluateSpec, EvaluateStage, EvaluationOutput, EvaluationRecord, ModelSource,
    ModelVariant,
};
pub use finetune::{FinetuneSpec, FinetuneStage};
pub use isolation::{IsolationOutput, IsolationStage};
pub use label::{CheckedGrasp, Feasibility, LabelOutput, LabelStage, Picks};
pub use policy::{PolicyModel, PolicyStage, service_settings, training_depth_offsets};
pub use render::{FrameRecord, FramesRecord, RenderOutput, RenderStage};
pub use report::{ReportOutput, ReportSet, ReportStage, SummaryEntry, Titled};
pub use sample::{SampleOutput, SampleStage};
pub use sweep::{SweepEpisodes, SweepMember, SweepReportStage};
pub use train::{PretrainSpec, TrainStage};
pub use wiring::{AssemblyPipeline, names};
pub use worker::{WORKER, WORKER_ENV, worker_path};

/// What the learning stages (fine-tune, pre-train) reserve on a cluster: a day and 8 GB, for
/// datasets held in memory and pre-trainings of hours.
const LEARNING: Reservation = Reservation {
    memory_mb: 8192,
    time_limit_s: 24 * 3600,
};

/// What the stages that plan on many frames or objects (policy, corpus) reserve: 2 hours and
/// 4 GB.
const PLANNING: Reservation = Reservation {
    memory_mb: 4096,
    time_limit_s: 2 * 3600,
};

/// An experiment file as the paper's pipeline reads it.
#[derive(Clone, Debug, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// What the experiment is for, in a sentence.
    #[serde(default)]
    pub description: Option<String>,
    /// Every random choice of every stage is derived from this seed.
    pub seed: u64,
    /// A replicate of the training: another number renders other training frames (every
    /// frame's streams drawn anew) and fine-tunes from another seed, while the grasps, the
    /// evaluation frames and the base model's plans stay; 0, the default, is the experiment as
    /// it always was. `sweep: {grid: {replicate: [0, 1, 2]}}` trains three times, and the
    /// sweep report pools the replicates of each setting.
    #[serde(default)]
    pub replicate: u64,
    /// The part to grasp, in its object frame. `part`, `pick` and `place` make the task; an
    /// experiment without them only pretrains.
    #[serde(default)]
    pub part: Option<PartSpec>,
    /// Several parts in assembly order instead of one `part`: each step picks its part and
    /// places it among the fixture and the parts before it.
    #[serde(default)]
    pub assembly: Option<AssemblySpec>,
    #[serde(default)]
    pub gripper: Gripper,
    /// Sampler settings shared by both scenes.
    #[serde(default)]
    pub sampler: SamplerConfig,
    #[serde(default)]
    pub pick: Option<PickSpec>,
    #[serde(default)]
    pub place: Option<PlaceSpec>,
    #[serde(default)]
    pub label: LabelSpec,
    /// The Franka Panda that picks and places (its base pose, safety margin, motions).
    #[serde(default)]
    pub robot: RobotSpec,
    /// Named camera setups.
    #[serde(default)]
    pub cameras: BTreeMap<String, CameraSpec>,
    /// Depth frames of the part on the table, with the labelled grasps in them.
    #[serde(default)]
    pub render: Option<RenderSpec>,
    /// The Dex-Net dataset built from the frames (with `render`).
    #[serde(default)]
    pub build: BuildSpec,
    /// A base GQCNN fine-tuned on that dataset (with `render`).
    #[serde(default)]
    pub finetune: Option<FinetuneSpec>,
    /// A task-agnostic corpus and a base GQCNN trained on it.
    #[serde(default)]
    pub pretrain: Option<PretrainSpec>,
    /// Model variants planning grasps on unseen frames, checked on the robot task.
    #[serde(default)]
    pub evaluate: Option<EvaluateSpec>,
    /// Set on an assembly's steps, never in a file: the models over every step are the
    /// assembly's (`model: assembly`), so a step may be left with none of its own.
    #[serde(skip)]
    #[schemars(skip)]
    pub step_of_assembly: bool,
    /// Where the file writes the settings a failing stage's remedy names: a step of an
    /// assembly writes its part's under `assembly.parts[i]` or `assembly.export`.
    #[serde(skip)]
    #[schemars(skip)]
    pub written: WrittenKeys,
}

/// The keys a remedy names, as the experiment's file accepts them.
#[derive(Clone, Debug, PartialEq)]
pub struct WrittenKeys {
    pub resting: String,
    pub place_pose: String,
    pub fixtures: String,
    pub pick_sampling: String,
    pub place_sampling: String,
}

impl Default for WrittenKeys {
    fn default() -> Self {
        WrittenKeys {
            resting: "pick.resting".into(),
            place_pose: "place.part_pose".into(),
            fixtures: "place.obstacles".into(),
            pick_sampling: "pick.sampling".into(),
            place_sampling: "place.sampling".into(),
        }
    }
}

/// The assembly step an experiment describes: the part, and where it is picked and placed.
#[derive(Clone, Copy)]
pub struct Assembly<'a> {
    pub part: &'a PartSpec,
    pub pick: &'a PickSpec,
    pub place: &'a PlaceSpec,
}

impl Experiment {
    /// The dynamic criterion's physics, with the task's friction where it gives none.
    pub fn dynamics(&self) -> DynamicsSpec {
        self.evaluate
            .as_ref()
            .map(|ev| ev.dynamics.clone())
            .unwrap_or_default()
            .with_task_friction(self.sampler.friction)
    }

    /// The fine-tune's seed: the experiment's in replicate 0, else one of its own.
    pub fn training_seed(&self) -> u64 {
        if self.replicate == 0 {
            return self.seed;
        }
        let h = blake3::hash(format!("{}/replicate/{}", self.seed, self.replicate).as_bytes());
        u64::from_le_bytes(h.as_bytes()[..8].try_into().expect("8 bytes"))
    }

    /// The assembly step, or `None` for a pretraining-only experiment; half of one is an error.
    pub fn assembly(&self) -> Result<Option<Assembly<'_>>> {
        match (&self.part, &self.pick, &self.place) {
            (Some(part), Some(pick), Some(place)) => Ok(Some(Assembly { part, pick, place })),
            (None, None, None) => Ok(None),
            (part, pick, place) => {
                let missing: Vec<&str> = [
                    ("part", part.is_none()),
                    ("pick", pick.is_none()),
                    ("place", place.is_none()),
                ]
                .into_iter()
                .filter_map(|(name, absent)| absent.then_some(name))
                .collect();
                bail!(
                    "the experiment has part of a task: `part`, `pick` and `place` go together; missing: `{}`",
                    missing.join("`, `")
                )
            }
        }
    }

    /// What the pick-and-place check of this experiment needs.
    pub fn feasibility(&self) -> Result<Feasibility> {
        let assembly = self.assembly()?.ok_or_else(|| {
            anyhow::anyhow!("the experiment has no task (`part`, `pick`, `place`)")
        })?;
        Ok(assembly.feasibility(self, assembly.place_scene()))
    }
}

impl Assembly<'_> {
    pub fn pick_scene(&self) -> SceneSpec {
        self.pick_scene_resting(self.pick.resting())
    }

    /// The pick scene with the part resting as `resting` says, at the file's position.
    pub fn pick_scene_resting(&self, resting: Resting) -> SceneSpec {
        SceneSpec::Pick {
            resting,
            position: self.pick.position,
        }
    }

    pub fn place_scene(&self) -> SceneSpec {
        SceneSpec::Place {
            part_pose: self.place.part_pose.clone(),
            relative_to: self.place.relative_to.clone(),
            obstacles: self.place.obstacles.clone(),
        }
    }

    fn feasibility(&self, e: &Experiment, place: SceneSpec) -> Feasibility {
        Feasibility {
            part: self.part.clone(),
            gripper: e.gripper.clone(),
            pick: self.pick_scene(),
            place,
            robot: e.robot.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub intrinsics: IntrinsicsSpec,
    pub extrinsics: ExtrinsicsSpec,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    /// The name of a camera setup in `cameras`.
    pub camera: String,
    pub frames: u64,
    /// The first frame's index; frames are seeded by index, so disjoint ranges are disjoint sets.
    #[serde(default)]
    pub first_frame: u64,
    pub placement: Placement,
    #[serde(default)]
    pub camera_jitter: Option<CameraJitter>,
    #[serde(default)]
    pub noise: NoiseSpec,
}

impl CameraSpec {
    /// The intrinsics and the extrinsics resolve (a camera above the table, looking down).
    pub fn validate(&self) -> Checked {
        self.intrinsics
            .resolve()
            .map_err(|e| Invalid::new("intrinsics", e))?;
        match &self.extrinsics {
            ExtrinsicsSpec::Pose(p) => p.validate().map_err(|e| e.within("extrinsics.pose"))?,
            ExtrinsicsSpec::LookAt { position, target } => {
                lengths("extrinsics.look_at.position", position)?;
                lengths("extrinsics.look_at.target", target)?;
            }
        }
        self.extrinsics
            .resolve()
            .map_err(|e| Invalid::new("extrinsics", e))?;
        Ok(())
    }

    /// A crop of `crop` px fits this camera's image; `path` is the key that set the crop.
    pub fn fits_crop(&self, path: &str, crop: usize, name: &str) -> Checked {
        let Ok(k) = self.intrinsics.resolve() else {
            return Ok(()); // reported with the camera
        };
        check_crop(crop, k.width as usize, k.height as usize)
            .map_err(|e| Invalid::new(path, format!("{e} of camera `{name}`")))
    }
}

impl RenderSpec {
    pub fn validate(&self) -> Checked {
        at_least("frames", self.frames, 1)?;
        self.placement
            .validate()
            .map_err(|e| e.within("placement"))?;
        if let Some(j) = &self.camera_jitter {
            j.validate().map_err(|e| e.within("camera_jitter"))?;
        }
        self.noise.validate().map_err(|e| e.within("noise"))
    }
}

/// The part: `{parts: [...]}`, a union of posed primitives, or `{mesh: {file, unit}}`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PartSpec {
    Parts(Vec<Part>),
    Mesh(MeshSpec),
}

impl PartSpec {
    pub fn solid(&self) -> Result<Solid> {
        match self {
            PartSpec::Parts(parts) => Solid::new(parts),
            PartSpec::Mesh(m) => Solid::from_mesh(m.load()?),
        }
    }

    /// What a title's `{part}` says: a mesh's file stem, else "part".
    pub fn name(&self) -> String {
        match self {
            PartSpec::Mesh(m) => m
                .file
                .as_path()
                .file_stem()
                .map_or("part".into(), |s| s.to_string_lossy().into_owned()),
            PartSpec::Parts(_) => "part".into(),
        }
    }

    /// Its key form (`#[key(with = PartSpec::key_form)]`).
    fn key_form(&self) -> PartParams<'_> {
        match self {
            PartSpec::Parts(parts) => PartParams::Parts(parts),
            PartSpec::Mesh(m) => PartParams::Mesh(m.into()),
        }
    }

    /// The mesh file as an input: it enters the stages that read it by content.
    pub fn mesh_input(&self) -> Option<Input> {
        match self {
            PartSpec::Parts(_) => None,
            PartSpec::Mesh(m) => Some(Input::file("mesh", m.file.as_path())),
        }
    }
}

/// A mesh part is read by content: its file is the stage's input `mesh`.
impl Inputs for PartSpec {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        inputs.extend(self.mesh_input());
    }
}

/// A scene's fixtures are built from their meshes, which enter by content.
impl Inputs for SceneSpec {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        inputs.extend(obstacle_inputs(self.obstacles()));
    }
}

/// So are the robot's obstacles.
impl Inputs for RobotSpec {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        inputs.extend(obstacle_inputs(&self.obstacles));
    }
}

/// A model folder's files as inputs `<role>.meta` and `<role>.weights`: by content, so that
/// moving the folder reruns nothing.
fn model_folder_inputs(role: &str, dir: &Path) -> [Input; 2] {
    [
        Input::file(&format!("{role}.meta"), dir.join(META_FILE)),
        Input::file(&format!("{role}.weights"), dir.join(WEIGHTS_FILE)),
    ]
}

/// `absent_if` of a count whose zero is how keys were before it existed.
fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// `absent_if` of a flag whose `true` is how keys were before it existed.
fn is_true(b: &bool) -> bool {
    *b
}

/// The mesh files of obstacles (a scene's fixtures, the robot's), as inputs: a stage that builds
/// them reads them, so they enter its key by content.
fn obstacle_inputs<'a>(obstacles: impl IntoIterator<Item = &'a ObstacleSpec>) -> Vec<Input> {
    obstacles
        .into_iter()
        .filter_map(|o| {
            o.mesh_file()
                .map(|file| Input::file(&format!("obstacle.{}", o.name), file))
        })
        .collect()
}

/// The part as it enters a key: primitives as written, a mesh by its unit only. The mesh's
/// contents enter as an input, so moving the file reruns nothing.
#[derive(Serialize)]
#[serde(rename_all = "snake_case")]
enum PartParams<'a> {
    Parts(&'a [Part]),
    Mesh(mesh::KeyForm),
}

/// How many grasps to look for in a scene.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Sampling {
    pub runs: usize,
    pub grasps_per_run: usize,
    /// Keep only approaches within this angle of straight down (degrees).
    #[serde(default)]
    pub max_approach_angle_deg: Option<f64>,
}

impl Sampling {
    pub fn validate(&self) -> Checked {
        at_least("runs", self.runs as u64, 1)?;
        at_least("grasps_per_run", self.grasps_per_run as u64, 1)?;
        if let Some(a) = self.max_approach_angle_deg {
            expect("max_approach_angle_deg", a > 0.0 && a <= 90.0, || {
                format!("must be in (0, 90] degrees from straight down, got {a}")
            })?;
        }
        Ok(())
    }
}

/// The pick scene: the part resting on the table.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PickSpec {
    /// How the part lies on the table: `most_probable` when left out, and for a CAD export's
    /// parts `first_valid` (the most probable stable pose that admits a valid grasp).
    #[serde(default)]
    pub resting: Option<Resting>,
    /// Where on the table (x, y in m) the part's centre of mass is.
    #[serde(default = "table_centre")]
    pub position: [f64; 2],
    pub sampling: Sampling,
}

impl PickSpec {
    /// Its resting pose, `most_probable` where the file leaves it out.
    pub fn resting(&self) -> Resting {
        self.resting.clone().unwrap_or(Resting::MostProbable)
    }
}

fn table_centre() -> [f64; 2] {
    [0.5, 0.0]
}

/// The place scene: the part in its assembled pose among the fixtures.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlaceSpec {
    /// T_world_object, or T_obstacle_object with `relative_to`.
    pub part_pose: PoseSpec,
    /// The obstacle `part_pose` is given relative to.
    #[serde(default)]
    pub relative_to: Option<String>,
    /// Platform and fixtures, as boxes in the world.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    pub sampling: Sampling,
}

#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LabelSpec {
    #[serde(default)]
    pub method: LabelMethod,
    /// For `proximity`, and for dropping near-duplicate pick grasps with either method.
    #[serde(default)]
    pub tolerance: Tolerance,
    /// Also label the pick grasps with the part alone in its assembled pose (the fixture and
    /// the earlier parts removed, the paper's GraspIt! setup) and publish what the place
    /// scene takes away (`isolation.json`; an assembly's in `episodes.md`).
    #[serde(default)]
    pub compare_isolated: bool,
}

#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum LabelMethod {
    /// The paper's: a place grasp lies within the tolerance of the pick grasp.
    #[default]
    Proximity,
    /// The robot check: the Panda picks the part with the grasp and places it.
    Feasibility,
}
