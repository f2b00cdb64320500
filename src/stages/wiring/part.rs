//! One part's stages, a single-part experiment's or an assembly step's: sample, label, render,
//! build, fine-tune, and per model and set the policy, the evaluation and the report.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result};

use crate::model::device::DeviceSetting;
use crate::model::job::TrainedOutput;
use crate::model::numerics::Numerics;

use super::names;
use crate::dataset::crop::negative_offsets_deg;
use crate::engine::{Instance, Produced, Upstream};
use crate::evaluate::criterion;
use crate::policy::spec::{DepthRange, PolicySpec};
use crate::scene::{Resting, SceneSpec};
use crate::spec::Invalid;
use crate::stages::cost::DatasetSize;
use crate::stages::evaluate::{self, EvaluationOutput};
use crate::stages::policy::PolicyModel;
use crate::stages::report;
use crate::stages::{
    Assembly, BuildStage, CameraSpec, DatapointLabels, EvalSet, EvaluateSpec, EvaluateStage,
    Experiment, FinetuneStage, HoldCheck, IsolationStage, LabelMethod, LabelOutput, LabelStage,
    ModelSource, ModelVariant, Picks, PolicyStage, RenderOutput, RenderStage, ReportStage,
    SampleStage, Sampling,
};

/// The most a step's build can hold, for its fine-tune's estimate.
pub(super) fn dataset_size(e: &Experiment, assembly: &Assembly) -> DatasetSize {
    let sampling = &assembly.pick.sampling;
    let depths = e.build.depths.as_ref().map_or(0, |d| d.offsets_m.len());
    DatasetSize::of_build(
        e.render.as_ref().map_or(0, |r| r.frames as usize),
        sampling.runs * sampling.grasps_per_run,
        1 + negative_offsets_deg().len() + depths,
        e.build.val_fraction,
    )
}

/// sample, label, and with `render` render, build and finetune.
pub(super) fn stages(e: &Experiment, assembly: Assembly) -> Result<Vec<Instance>> {
    let sample = |scene: SceneSpec, sampling: &Sampling| SampleStage {
        seed: e.seed,
        part: assembly.part.clone(),
        gripper: e.gripper.clone(),
        sampler: e.sampler.clone(),
        sampling: sampling.clone(),
        scene,
    };
    let sample_pick = sample(assembly.pick_scene(), &assembly.pick.sampling);
    let mut stages = Vec::new();
    // Under `first_valid` the label stage samples the pick scene itself, in each pose it tries.
    let first_valid = assembly.pick.resting() == Resting::FirstValid;
    let pick = (!first_valid).then(|| {
        let (instance, pick) = Instance::produced(names::SAMPLE_PICK, sample_pick.clone());
        stages.push(instance);
        pick
    });
    let picks = |chosen_by: Option<&Produced<LabelOutput>>| match &pick {
        Some(pick) => Picks::Sampled(pick.as_input("pick")),
        None => Picks::Posed {
            sample: sample_pick.clone(),
            chosen_by: chosen_by.map(|l| l.as_input("chosen_by")),
        },
    };
    // Labels against a place scene: its grasps for proximity, the robot check for feasibility.
    let mut label = |place_scene: SceneSpec,
                     sample_name: &str,
                     label_name: &str,
                     chosen_by: Option<&Produced<LabelOutput>>| {
        let (feasibility, place) = match e.label.method {
            LabelMethod::Proximity => {
                let (instance, place) =
                    Instance::produced(sample_name, sample(place_scene, &assembly.place.sampling));
                stages.push(instance);
                (None, Some(place.as_input("place")))
            }
            LabelMethod::Feasibility => (Some(assembly.feasibility(e, place_scene)), None),
        };
        let (instance, labels) = Instance::produced(
            label_name,
            LabelStage {
                tolerance: e.label.tolerance,
                feasibility,
                pick: picks(chosen_by),
                place,
                written: e.written.clone(),
            },
        );
        stages.push(instance);
        labels
    };
    let labels = label(
        assembly.place_scene(),
        names::SAMPLE_PLACE,
        names::LABEL,
        None,
    );
    if e.label.compare_isolated {
        // The part alone is picked in the pose the scene's labels took.
        let alone = label(
            assembly.place_scene().isolated()?,
            names::SAMPLE_PLACE_ALONE,
            names::LABEL_ALONE,
            Some(&labels),
        );
        stages.push(
            Instance::new(
                names::ISOLATION,
                IsolationStage {
                    in_scene: labels.as_input("in_scene"),
                    alone: alone.as_input("alone"),
                },
            )
            .published(),
        );
    }
    let mut training = None;
    let mut finetuned = None;
    if let Some(r) = &e.render {
        let camera = camera(e, &r.camera).context("render.camera")?;
        let (instance, frames) = Instance::produced(
            names::RENDER,
            RenderStage {
                part: assembly.part.clone(),
                resting: assembly.pick.resting(),
                camera: camera.clone(),
                first_frame: r.first_frame,
                frames: r.frames,
                placement: r.placement.clone(),
                camera_jitter: r.camera_jitter.clone(),
                noise: r.noise.clone(),
                labels: Some(labels.as_input("labels")),
                carries_grasps: true,
                replicate: e.replicate,
            },
        );
        stages.push(instance);
        let checked = e.build.labels.executed();
        let (instance, dataset) = Instance::produced(
            names::BUILD,
            BuildStage {
                seed: e.seed,
                spec: e.build.clone(),
                frames: frames.as_input("frames"),
                hold: (e.build.depths.is_some() || checked).then(|| {
                    // The datapoints are executed as the evaluation's policy executes its
                    // grasps.
                    let policy = e.evaluate.as_ref().map(|ev| &ev.policy);
                    HoldCheck {
                        part: assembly.part.clone(),
                        place: assembly.place_scene(),
                        gripper: e.gripper.clone(),
                        sampler: e.sampler.clone(),
                        approach: policy.map(|p| p.approach).unwrap_or_default(),
                        gripper_width_m: policy.map_or_else(
                            || PolicySpec::default().sampler.gripper_width_m,
                            |p| p.sampler.gripper_width_m,
                        ),
                        robot: checked.then(|| e.robot.clone()),
                        dynamics: (e.build.labels == DatapointLabels::Simulated)
                            .then(|| e.dynamics()),
                    }
                }),
            },
        );
        stages.push(instance);
        if let Some(f) = &e.finetune {
            let (instance, model) = Instance::produced(
                names::FINETUNE,
                FinetuneStage {
                    seed: e.training_seed(),
                    numerics: f.train.numerics().context("finetune.train")?,
                    spec: f.clone(),
                    dataset: dataset.as_input("dataset"),
                    size: dataset_size(e, &assembly),
                },
            );
            stages.push(instance);
            finetuned = Some(model);
        }
        training = Some(frames);
    } else if e.finetune.is_some() {
        Err(Invalid::new(
            "finetune",
            "needs `render` (and `build`) to make its dataset",
        ))?;
    }
    if let Some(ev) = &e.evaluate {
        let trained = Trained {
            frames: training.as_ref(),
            model: finetuned.as_ref(),
            resting_from: first_valid.then_some(&labels),
        };
        stages.extend(evaluate_stages(e, assembly, ev, trained)?);
    }
    Ok(stages)
}

/// A camera setup by name, with the names there are when it is not one.
fn camera<'a>(e: &'a Experiment, name: &str) -> Result<&'a CameraSpec> {
    e.cameras.get(name).ok_or_else(|| {
        let names: Vec<&str> = e.cameras.keys().map(String::as_str).collect();
        let hint = crate::spec::did_you_mean(name, names.iter().copied())
            .map(|n| format!(" (did you mean `{n}`?)"))
            .unwrap_or_default();
        anyhow::anyhow!(
            "`{name}` is not a camera setup; `cameras` has: {}{hint}",
            names.join(", ")
        )
    })
}

/// What the evaluation takes from the training side of an experiment, where it has one.
struct Trained<'a> {
    frames: Option<&'a Produced<RenderOutput>>,
    model: Option<&'a Produced<TrainedOutput>>,
    /// The labels that say the resting pose `first_valid` took.
    resting_from: Option<&'a Produced<LabelOutput>>,
}

/// Per set `render.<set>`; per model and set `policy.<model>.<set>` and
/// `evaluate.<model>.<set>`; and the `report` over all of them.
fn evaluate_stages(
    e: &Experiment,
    assembly: Assembly,
    ev: &EvaluateSpec,
    trained: Trained<'_>,
) -> Result<Vec<Instance>> {
    let names = ev.models.iter().map(|m| ("models", &m.name));
    let names = names.chain(ev.sets.iter().map(|s| ("sets", &s.name)));
    let mut seen = std::collections::BTreeSet::new();
    let mut index = std::collections::BTreeMap::<&str, usize>::new();
    for (list, name) in names {
        let i = index.entry(list).or_default();
        let path = format!("evaluate.{list}[{i}].name");
        *i += 1;
        evaluate::check_name(&path, name)?;
        if !seen.insert((list, name)) {
            Err(Invalid::new(
                path,
                format!("`{name}` appears twice in `{list}`"),
            ))?;
        }
    }
    let mut stages = Vec::new();
    let mut evaluations = BTreeMap::new();
    for set in &ev.sets {
        let at = || format!("evaluate.sets: set `{}`", set.name);
        let camera = camera(e, &set.camera).with_context(|| format!("{}: camera", at()))?;
        let placement = set
            .placement
            .clone()
            .or_else(|| e.render.as_ref().map(|r| r.placement.clone()))
            .with_context(|| {
                format!(
                    "{}: needs a `placement` (there is no `render` to take it from)",
                    at()
                )
            })?;
        let (instance, frames) = Instance::produced(
            names::render_set(&set.name),
            RenderStage {
                part: assembly.part.clone(),
                resting: assembly.pick.resting(),
                camera: camera.clone(),
                first_frame: set.first_frame,
                frames: set.frames,
                placement,
                camera_jitter: None,
                noise: set
                    .noise
                    .clone()
                    .or_else(|| e.render.as_ref().map(|r| r.noise.clone()))
                    .unwrap_or_default(),
                labels: trained.resting_from.map(|l| l.as_input("labels")),
                carries_grasps: false,
                // The evaluation frames are the same for every replicate.
                replicate: 0,
            },
        );
        stages.push(instance);
        for (mi, m) in ev.models.iter().enumerate() {
            let planned = Planned {
                experiment: e,
                assembly,
                model: (mi, m),
                set,
                frames: frames.as_input("frames"),
                trained: trained.model.map(|p| p.as_input("model")),
                training: trained.frames.map(|p| p.as_input("training")),
            };
            let (instances, evaluation) = planned.stages(
                names::policy(&m.name, &set.name),
                names::evaluate(&m.name, &set.name),
            )?;
            stages.extend(instances);
            let role = report::evaluation_role(&m.name, &set.name);
            evaluations.insert(
                (m.name.clone(), set.name.clone()),
                evaluation.as_input(role),
            );
        }
    }
    let (models, sets) = titles(ev, &assembly.part.name())?;
    if ev.models.is_empty() {
        // A step whose every model is over all the steps: the assembly's episodes report it.
        return Ok(stages);
    }
    stages.push(
        Instance::new(
            names::REPORT,
            ReportStage {
                models,
                sets: ev
                    .sets
                    .iter()
                    .zip(sets)
                    .map(|(s, set)| report::ReportSet {
                        set,
                        paper: s.paper.clone(),
                    })
                    .collect(),
                evaluations,
            },
        )
        .published(),
    );
    Ok(stages)
}

/// The tables' titles of the models and the sets, their `{frames}` and `{part}` filled in.
pub(super) fn titles(
    ev: &EvaluateSpec,
    part: &str,
) -> Result<(Vec<report::Titled>, Vec<report::Titled>)> {
    let titled = |list: &str, i: usize, name: &String, title: &Option<String>, frames| {
        let title = match title {
            Some(t) => evaluate::expand_title(t, frames, part)
                .map_err(|e| Invalid::new(format!("evaluate.{list}[{i}].title"), e))?,
            None => name.clone(),
        };
        Ok::<_, Invalid>(report::Titled {
            name: name.clone(),
            title,
        })
    };
    let models = (ev.models.iter().enumerate())
        .map(|(i, m)| titled("models", i, &m.name, &m.title, None))
        .collect::<Result<_, _>>()?;
    let sets = (ev.sets.iter().enumerate())
        .map(|(i, s)| titled("sets", i, &s.name, &s.title, Some(s.frames)))
        .collect::<Result<_, _>>()?;
    Ok((models, sets))
}

/// A model's plans on a set and their robot check: the inputs they are made from.
pub(super) struct Planned<'a> {
    pub(super) experiment: &'a Experiment,
    pub(super) assembly: Assembly<'a>,
    /// Its index in `evaluate.models`, and the variant.
    pub(super) model: (usize, &'a ModelVariant),
    pub(super) set: &'a EvalSet,
    pub(super) frames: Upstream<RenderOutput>,
    /// The network a `finetuned` or `assembly` model plans with.
    pub(super) trained: Option<Upstream<TrainedOutput>>,
    /// The training frames, for `depth_range: training`.
    pub(super) training: Option<Upstream<RenderOutput>>,
}

impl Planned<'_> {
    /// `policy` and `evaluate`, under these names, and the evaluation's handle.
    pub(super) fn stages(
        self,
        policy: String,
        evaluate: String,
    ) -> Result<([Instance; 2], Produced<EvaluationOutput>)> {
        let e = self.experiment;
        let ev = e.evaluate.as_ref().expect("a set to evaluate on");
        let (mi, m) = self.model;
        let at = |key: &str| format!("evaluate.models[{mi}].{key}");
        let crop_size = match (&m.model, m.crop_size) {
            (_, Some(c)) => c,
            (ModelSource::Finetuned | ModelSource::Assembly, None) => e.build.crop_size,
            (ModelSource::Folder(_), None) => Err(Invalid::new(
                at("model"),
                "a model folder needs `crop_size`, the square (px) its training crops were cut \
                 at",
            ))?,
        };
        let model = match (&m.model, self.trained) {
            (ModelSource::Folder(dir), _) => PolicyModel::Folder(dir.clone()),
            (_, Some(model)) => PolicyModel::Trained(model),
            (_, None) => Err(Invalid::new(
                at("model"),
                "`finetuned`, but the experiment has no `finetune`",
            ))?,
        };
        let training = match (ev.policy.depth_range, self.training) {
            (DepthRange::Sampler, _) => None,
            (DepthRange::Training, Some(frames)) => Some(frames),
            (DepthRange::Training, None) => Err(Invalid::new(
                "evaluate.policy.depth_range",
                "`training` takes the depths from the training frames, but the experiment has \
                 no `render`; use `sampler`",
            ))?,
        };
        let mut settings = ev.policy.clone();
        if let Some(hand) = &mut settings.hand {
            // The fingers are checked as the robot opens them.
            hand.opening_m = e.gripper.opening;
        }
        let (policy, plans) = Instance::produced(
            policy,
            PolicyStage {
                seed: e.seed,
                policy: settings,
                // The policy scores on the CPU.
                numerics: Numerics::resolve(ev.policy.numerics, DeviceSetting::Cpu)?,
                crop_size,
                model,
                images: self.frames.clone(),
                frames: self.set.frames,
                training,
            },
        );
        let (evaluate, evaluation) = Instance::produced(
            evaluate,
            EvaluateStage {
                model: m.name.clone(),
                set: self.set.name.clone(),
                part: self.assembly.part.clone(),
                gripper: e.gripper.clone(),
                sampler: e.sampler.clone(),
                place: self.assembly.place_scene(),
                robot: e.robot.clone(),
                dynamics: e.dynamics(),
                criteria: criterion::registered_beyond_built_in(),
                frames: self.frames,
                plans: plans.as_input("plans"),
            },
        );
        Ok(([policy, evaluate], evaluation))
    }
}
