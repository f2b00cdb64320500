//! The pipeline's wiring: which stage instances an experiment makes, under which names, with
//! which inputs. Instance names are made here only and handed to the stages that read them.

use anyhow::{Context as _, Result, bail};
use serde_json::Value as Json;

use crate::model::device::DeviceSetting;
use crate::model::job::TrainedOutput;
use crate::model::numerics::Numerics;

use super::cost::DatasetSize;
use super::evaluate;
use super::policy::PolicyModel;
use super::report;
use super::{
    Assembly, BuildOutput, BuildStage, CameraSpec, CorpusStage, DatapointLabels, EpisodesStage,
    EvalSet, EvaluateSpec, EvaluateStage, Experiment, FinetuneStage, HoldCheck, IsolationStage,
    LabelMethod, LabelOutput, LabelStage, MergeStage, ModelSource, ModelVariant, OverSteps, Picks,
    PolicyStage, RenderOutput, RenderStage, ReportStage, SampleStage, Sampling, SweepEpisodes,
    SweepMember, SweepReportStage, TrainStage,
};
use crate::dataset::crop::negative_offsets_deg;
use crate::engine::stage::SweepVariant;
use crate::engine::{Instance, Pipeline, Produced, Upstream};
use crate::policy::cem::{DepthRange, PolicySpec};
use crate::scene::{Resting, SceneSpec};
use crate::spec::Invalid;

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
        let Some(ev) = whole.evaluate.as_ref() else {
            return Ok(Vec::new());
        };
        let step_name = |s: &SweepVariant<'_, Experiment>| step_name(s.label).to_string();
        let mut stages = Vec::new();
        let over_steps: Vec<(usize, &ModelVariant)> = ev
            .models
            .iter()
            .enumerate()
            .filter(|(_, m)| m.model == ModelSource::Assembly)
            .collect();
        if let (false, Some(f)) = (over_steps.is_empty(), &whole.finetune) {
            let (instance, dataset) = Instance::produced(
                names::BUILD_OVER_STEPS,
                MergeStage {
                    builds: steps
                        .iter()
                        .map(|s| {
                            Upstream::<BuildOutput>::of_variant(
                                &step_name(s),
                                s.label,
                                names::BUILD,
                            )
                        })
                        .collect(),
                },
            );
            stages.push(instance);
            let (instance, model) = Instance::produced(
                names::FINETUNE_OVER_STEPS,
                FinetuneStage {
                    seed: whole.training_seed(),
                    numerics: f.train.numerics().context("finetune.train")?,
                    spec: f.clone(),
                    dataset: dataset.as_input("dataset"),
                    size: steps
                        .iter()
                        .map(|s| {
                            let assembly = s.experiment.assembly()?.expect("a step is one part");
                            Ok(dataset_size(s.experiment, &assembly))
                        })
                        .sum::<Result<DatasetSize>>()?,
                },
            );
            stages.push(instance);
            for s in steps {
                let (e, step) = (s.experiment, step_name(s));
                let assembly = e.assembly()?.expect("a step is one part");
                for set in &ev.sets {
                    for &(mi, m) in &over_steps {
                        let planned = Planned {
                            experiment: e,
                            assembly,
                            model: (mi, m),
                            set,
                            frames: Upstream::of_variant(
                                "frames",
                                s.label,
                                &names::render_set(&set.name),
                            ),
                            trained: Some(model.as_input("model")),
                            training: Some(Upstream::of_variant(
                                "training",
                                s.label,
                                names::RENDER,
                            )),
                        };
                        stages.extend(planned.stages(
                            names::policy_over_steps(&m.name, &set.name, &step),
                            names::evaluate_over_steps(&m.name, &set.name, &step),
                        )?);
                    }
                }
            }
        }
        let (models, sets) = assembly_titles(ev)?;
        stages.push(
            Instance::new(
                names::EPISODES,
                EpisodesStage {
                    steps: steps
                        .iter()
                        .map(|s| (s.label.to_string(), step_name(s)))
                        .collect(),
                    models,
                    sets,
                    evaluation_task: names::evaluate,
                    over_steps: OverSteps {
                        models: over_steps.iter().map(|(_, m)| m.name.clone()).collect(),
                        evaluation_task: names::evaluate_over_steps,
                    },
                    isolation_task: whole.label.compare_isolated.then_some(names::ISOLATION),
                },
            )
            .published(),
        );
        Ok(stages)
    }

    fn findings(&self, kind: &str, out: &std::path::Path) -> Result<Vec<String>> {
        match kind {
            "sample" => super::sample::findings(out),
            "label" => super::label::findings(out),
            "isolation" => super::isolation::findings(out),
            "render" => super::render::findings(out),
            "build" | "merge" => super::build::findings(out),
            "finetune" | "train" => super::finetune::findings(out),
            "policy" => super::policy::findings(out),
            "evaluate" => super::evaluate::findings(out),
            // Reports and the corpus are read where they are published.
            _ => Ok(Vec::new()),
        }
    }

    fn metrics(&self, kind: &str, out: &std::path::Path) -> Result<Vec<(String, String)>> {
        match kind {
            "report" => super::report::metrics(out),
            "episodes" => super::episodes::metrics(out),
            _ => Ok(Vec::new()),
        }
    }

    fn stages(&self, e: &Experiment) -> Result<Vec<Instance>> {
        e.validate()?;
        let mut stages = Vec::new();
        if let Some(p) = &e.pretrain {
            let (instance, corpus) = Instance::produced(
                names::CORPUS,
                CorpusStage {
                    seed: e.seed,
                    spec: p.corpus.clone(),
                },
            );
            stages.push(instance);
            let c = &p.corpus;
            let corpus_size = DatasetSize::of_corpus(
                c.total_objects(),
                c.stable_poses,
                c.grasps_per_pose,
                c.images_per_pose,
                c.val_fraction,
            );
            let chunks = p.chunks();
            let mut resume = None;
            for (i, &(first, epochs)) in chunks.iter().enumerate() {
                let name = if i + 1 == chunks.len() {
                    names::PRETRAIN.to_string()
                } else {
                    names::pretrain_chunk(first + epochs)
                };
                let mut train = p.train.clone();
                train.epochs = epochs;
                let (instance, chunk) = Instance::produced(
                    name,
                    TrainStage {
                        seed: e.seed,
                        architecture: p.architecture.clone(),
                        numerics: train.numerics().context("pretrain.train")?,
                        train,
                        dataset: corpus.as_input("dataset"),
                        resume: resume.take(),
                        corpus: corpus_size,
                        first_epoch: first,
                    },
                );
                stages.push(instance);
                resume = Some(chunk.as_input("resume"));
            }
        }
        match e.assembly()? {
            Some(assembly) => stages.extend(assembly_stages(e, assembly)?),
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
        let has = |v: &SweepVariant<'_, Experiment>, name: &str| {
            v.stages
                .iter()
                .any(|s| s.name == name)
                .then(|| name.to_string())
        };
        // `v`'s own stages, as a member of `of`, the sweep's variant.
        let member = |v: &SweepVariant<'_, Experiment>,
                      of: &SweepVariant<'_, Experiment>,
                      step: Option<&str>| SweepMember {
            label: v.label.to_string(),
            variant: of.label.to_string(),
            assignments: match step {
                None => v.assignments.to_vec(),
                Some(step) => (v.assignments.iter().cloned())
                    .chain([(STEP_AXIS.to_string(), Json::from(step))])
                    .collect(),
            },
            report_task: has(v, names::REPORT),
            finetune_task: has(v, names::FINETUNE),
            episodes: None,
        };
        // Its columns are the first variant's swept values: a `step` for some would not fit.
        if let (Some(one), Some(assembly)) = (
            sweep.iter().find(|v| v.parts.is_empty()),
            sweep.iter().find(|v| !v.parts.is_empty()),
        ) {
            bail!(
                "sweep variant `{}` is an assembly and `{}` a single part: a sweep's variants \
                 are all assemblies or all single parts",
                assembly.label,
                one.label
            );
        }
        let mut members = Vec::new();
        for v in sweep {
            if v.parts.is_empty() {
                members.push(member(v, v, None));
                continue;
            }
            for p in &v.parts {
                let step = (p.label.strip_prefix(v.label))
                    .and_then(|s| s.strip_prefix('@'))
                    .expect("a step's label is its variant's and its name");
                members.push(member(p, v, Some(step)));
            }
            if let (Some(task), Some(ev)) = (has(v, names::EPISODES), &v.experiment.evaluate) {
                let (models, sets) = assembly_titles(ev)?;
                members.push(SweepMember {
                    episodes: Some(SweepEpisodes { task, models, sets }),
                    ..member(v, v, Some(WHOLE_ASSEMBLY))
                });
            }
        }
        if members
            .iter()
            .all(|m| m.report_task.is_none() && m.episodes.is_none())
        {
            return Ok(Vec::new());
        }
        let experiment = sweep[0]
            .label
            .split('[')
            .next()
            .unwrap_or(sweep[0].label)
            .to_string();
        Ok(vec![
            Instance::new(
                names::SWEEP_REPORT,
                SweepReportStage {
                    experiment,
                    members,
                },
            )
            .published(),
        ])
    }
}

/// The swept value that tells an assembly's steps apart in a sweep's report, and its value for
/// the whole assembly.
const STEP_AXIS: &str = "step";
const WHOLE_ASSEMBLY: &str = "the assembly";

/// The titles of an assembly's models and sets, which speak of all its parts.
fn assembly_titles(ev: &EvaluateSpec) -> Result<(Vec<report::Titled>, Vec<report::Titled>)> {
    titles(ev, "every part")
}

/// A step's name, from its label `<variant>@<name>`.
fn step_name(label: &str) -> &str {
    label.rsplit_once('@').map_or(label, |(_, n)| n)
}

/// The most a step's build can hold, for its fine-tune's estimate.
fn dataset_size(e: &Experiment, assembly: &Assembly) -> DatasetSize {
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
fn assembly_stages(e: &Experiment, assembly: Assembly) -> Result<Vec<Instance>> {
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
            stages.extend(planned.stages(
                names::policy(&m.name, &set.name),
                names::evaluate(&m.name, &set.name),
            )?);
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
                evaluation_task: names::evaluate,
            },
        )
        .published(),
    );
    Ok(stages)
}

/// The tables' titles of the models and the sets, their `{frames}` and `{part}` filled in.
fn titles(ev: &EvaluateSpec, part: &str) -> Result<(Vec<report::Titled>, Vec<report::Titled>)> {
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
struct Planned<'a> {
    experiment: &'a Experiment,
    assembly: Assembly<'a>,
    /// Its index in `evaluate.models`, and the variant.
    model: (usize, &'a ModelVariant),
    set: &'a EvalSet,
    frames: Upstream<RenderOutput>,
    /// The network a `finetuned` or `assembly` model plans with.
    trained: Option<Upstream<TrainedOutput>>,
    /// The training frames, for `depth_range: training`.
    training: Option<Upstream<RenderOutput>>,
}

impl Planned<'_> {
    /// `policy` and `evaluate`, under these names.
    fn stages(self, policy: String, evaluate: String) -> Result<[Instance; 2]> {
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
        let evaluate = Instance::new(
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
                frames: self.frames,
                plans: plans.as_input("plans"),
            },
        );
        Ok([policy, evaluate])
    }
}
