//! `policy.<model>.<set>`: a model plans one grasp on each unseen frame of a set, in the
//! libtorch worker (gqcnn's cross-entropy planner).

use anyhow::{Context as _, Result, bail};

use super::model_folder_inputs;
use super::render::{RenderOutput, RenderStage};
use super::worker::run_job;
use crate::engine::dag::InputFrom;
use crate::engine::{
    Context, Dag, Declared, Input, Inputs, Output, Produces, Reservation, Stage, Store, Upstream,
};
use crate::grasp::record::PoseRecord;
use crate::model::job::{FrameFiles, Job, PlanJob, PlansOutput, TrainedOutput};
use crate::model::numerics::Numerics;
use crate::policy::sampler::{self, DepthView};
use crate::policy::spec::PolicySpec;
use crate::policy::{Approach, ImageGrasp};
use crate::service::Settings;
use crate::spec::FilePath;

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "policy";

/// Where a policy's network comes from, as the wiring resolved it.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyModel {
    /// The stage instance that trained it; its output folder holds the model folder.
    Trained(Upstream<TrainedOutput>),
    /// A model folder, entering by content.
    Folder(FilePath),
}

/// The model enters as an input: a trained one by its task, a folder by content (moving it
/// reruns nothing).
impl Inputs for PolicyModel {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        match self {
            PolicyModel::Trained(model) => model.push_inputs(inputs),
            PolicyModel::Folder(dir) => inputs.extend(model_folder_inputs("model", dir.as_path())),
        }
    }
}

/// `policy.<model>.<set>`: a grasp planned on every frame of the set by the model.
#[derive(Declared)]
pub struct PolicyStage {
    pub seed: u64,
    pub policy: PolicySpec,
    pub numerics: Numerics,
    pub crop_size: usize,
    #[key(input)]
    pub model: PolicyModel,
    /// The set's frames it plans on.
    #[key(input)]
    pub images: Upstream<RenderOutput>,
    /// How many frames the set has, for the scheduler's estimate (not a parameter: the
    /// frames come in as the input).
    #[key(skip)]
    pub frames: u64,
    /// The training frames, whose valid grasps set the search's depths (`depth_range:
    /// training`).
    #[key(input)]
    pub training: Option<Upstream<RenderOutput>>,
}

impl Produces for PolicyStage {
    type Output = PlansOutput;
}

impl Stage for PolicyStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn threads(&self) -> usize {
        self.numerics.threads
    }
    fn reservation(&self) -> Reservation {
        super::PLANNING
    }
    fn expected_seconds(&self) -> f64 {
        super::cost::policy_seconds(self.frames)
    }
    fn version(&self) -> u32 {
        // 2: LRN as a banded 1x1 convolution; mixture fallbacks, counted in plans.json.
        // 3: the same code; bumped with finetune 3, whose models it plans with, so that
        //    tests/digests.rs sees every changed output under a new version.
        // 4: exact numerics (ISAs and threads pinned, oneDNN's fully connected layers).
        // 5: the job file beside the output, not in it (it names the cache's folders).
        5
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
        run_job(ctx, Job::Plan(job))
    }
}

/// The lowest and highest TCP offset under the nearest surface that the training frames'
/// valid grasps show, measured as the policy's sampler measures its own.
pub fn training_depth_offsets(training: &RenderOutput, gripper_width_m: f64) -> Result<[f64; 2]> {
    let record = training.record()?;
    let widths: Vec<f64> = record
        .frames
        .iter()
        .flat_map(|f| &f.grasps)
        .filter(|g| g.valid)
        .map(|g| g.width_px * g.depth / record.intrinsics.fx)
        .collect();
    let narrowest = widths.iter().copied().reduce(f64::min);
    if let Some(narrowest) = narrowest.filter(|&w| w > gripper_width_m) {
        bail!(
            "evaluate.policy.sampler.gripper_width_m: {:.0} mm, narrower than every valid grasp \
             of the training frames (the narrowest spans {:.0} mm at its contacts): the policy \
             would plan none of them, and every trial would fail with `no grasp planned`. Set \
             it to the hand's opening (`gripper.opening`) or at least the part's width",
            gripper_width_m * 1e3,
            narrowest * 1e3
        );
    }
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

/// What `orchestrate grasp` and `serve` plan with, given an experiment: the settings of its
/// policy stage instance `label`, the model it plans with and the training frames' depth range
/// (both built in the cache), and its set's camera. A rendered frame of that set then gets the
/// plan the stage made on it.
pub fn service_settings(
    file: &std::path::Path,
    dag: &Dag,
    store: &Store,
    label: &str,
) -> Result<(Settings, Numerics)> {
    let found = dag.by_label(label).map(|i| dag.task(i));
    let Some((task, stage)) = found.and_then(|t| Some((t, t.stage_as::<PolicyStage>()?))) else {
        let known: Vec<&str> = (dag.graph.node_weights())
            .filter(|t| t.stage_as::<PolicyStage>().is_some())
            .map(|t| t.label())
            .collect();
        anyhow::bail!(
            "{}: no policy stage `{label}`; the experiment's are: {}",
            file.display(),
            known.join(", ")
        )
    };
    let built = |role: &str| -> Result<std::path::PathBuf> {
        let input = task
            .inputs
            .iter()
            .find(|i| i.role == role)
            .with_context(|| format!("{} has no input `{role}`", task.label()))?;
        match &input.from {
            InputFrom::File(path) => Ok(path.clone()),
            InputFrom::Task(i) => {
                let producer = dag.task(*i);
                if !store.contains(&producer.key) {
                    anyhow::bail!(
                        "{} is not built in {}: run `orchestrate run {} {}` first",
                        producer.label(),
                        store.root().display(),
                        file.display(),
                        producer.label()
                    );
                }
                Ok(store.out_dir(&producer.key))
            }
        }
    };
    let mut policy = stage.policy.clone();
    if task.inputs.iter().any(|i| i.role == "training") {
        let range = training_depth_offsets(
            &RenderOutput::at(&built("training")?),
            policy.sampler.gripper_width_m,
        )?;
        policy.sampler.depth_offsets_m = range;
    }
    let model_dir = if task.inputs.iter().any(|i| i.role == "model") {
        TrainedOutput::at(&built("model")?).model()
    } else {
        built("model.meta")?
            .parent()
            .context("the model file has no folder")?
            .to_path_buf()
    };
    // The set's camera, from the render stage that made its frames.
    let frames = task
        .inputs
        .iter()
        .find(|i| i.role == "frames")
        .context("a policy stage without frames")?;
    let camera = match &frames.from {
        InputFrom::Task(i) => dag.task(*i).stage_as::<RenderStage>().map(|r| &r.camera),
        InputFrom::File(_) => None,
    }
    .context("the frames come from no render stage")?;
    let settings = Settings {
        model: model_dir,
        crop_size: stage.crop_size,
        policy,
        seed: stage.seed,
        intrinsics: Some(camera.intrinsics.resolve()?),
        t_world_camera: Some(PoseRecord::from(&camera.extrinsics.resolve()?)),
        source: format!("{}: {}", file.display(), task.label()),
        min_quality: crate::service::DEFAULT_MIN_QUALITY,
    };
    Ok((settings, stage.numerics))
}

/// What `show` says of a policy artifact.
pub fn findings(out: &std::path::Path) -> Result<Vec<String>> {
    let p = PlansOutput::at(out).plans()?;
    let planned = p.frames.iter().filter(|f| f.plan.is_some()).count();
    let mut lines = vec![format!(
        "{planned} of {} frames planned; mixture fits that fell back: {} (in {} frames)",
        p.frames.len(),
        p.fallbacks,
        p.frames_with_fallbacks
    )];
    let refused: usize = (p.frames.iter().filter_map(|f| f.plan.as_ref()))
        .map(|plan| plan.refused_by_hand)
        .sum();
    if refused > 0 {
        lines.push(format!(
            "the hand check refused {refused} candidates whose open fingers would pass \
             through a surface the image shows"
        ));
    }
    Ok(lines)
}
