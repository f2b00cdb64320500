//! An assembly's stages over its steps: the episodes that chain the steps' evaluations, and a
//! network fine-tuned on every step's data together (`model: assembly`) with its plans.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result};

use super::names;
use super::part::{Planned, dataset_size, titles};
use crate::engine::stage::SweepVariant;
use crate::engine::{Instance, Upstream};
use crate::stages::cost::DatasetSize;
use crate::stages::episodes;
use crate::stages::isolation::IsolationOutput;
use crate::stages::report;
use crate::stages::{
    BuildOutput, EpisodesStage, EvaluateSpec, Experiment, FinetuneStage, MergeStage, ModelSource,
    ModelVariant,
};

pub(super) fn combine(
    whole: &Experiment,
    steps: &[SweepVariant<'_, Experiment>],
) -> Result<Vec<Instance>> {
    let Some(ev) = whole.evaluate.as_ref() else {
        return Ok(Vec::new());
    };
    let step_name = |s: &SweepVariant<'_, Experiment>| {
        s.part
            .expect("an assembly's steps are its parts")
            .to_string()
    };
    let mut stages = Vec::new();
    // Every step's evaluation of every model on every set, as the episodes read them.
    let mut evaluations = BTreeMap::new();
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
                        Upstream::<BuildOutput>::of_variant(&step_name(s), s.label, names::BUILD)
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
                        training: Some(Upstream::of_variant("training", s.label, names::RENDER)),
                    };
                    let (instances, evaluation) = planned.stages(
                        names::policy_over_steps(&m.name, &set.name, &step),
                        names::evaluate_over_steps(&m.name, &set.name, &step),
                    )?;
                    stages.extend(instances);
                    let role = episodes::evaluation_role(&step, &m.name, &set.name);
                    let which = (step.clone(), m.name.clone(), set.name.clone());
                    evaluations.insert(which, evaluation.as_input(role));
                }
            }
        }
    }
    let (models, sets) = assembly_titles(ev)?;
    for s in steps {
        let step = step_name(s);
        for m in ev
            .models
            .iter()
            .filter(|m| m.model != ModelSource::Assembly)
        {
            for set in &ev.sets {
                let role = episodes::evaluation_role(&step, &m.name, &set.name);
                let task = names::evaluate(&m.name, &set.name);
                let which = (step.clone(), m.name.clone(), set.name.clone());
                evaluations.insert(which, Upstream::of_variant(&role, s.label, &task));
            }
        }
    }
    let isolation = match whole.label.compare_isolated {
        true => (steps.iter())
            .map(|s| {
                let role = episodes::isolation_role(&step_name(s));
                Upstream::<IsolationOutput>::of_variant(&role, s.label, names::ISOLATION)
            })
            .collect(),
        false => Vec::new(),
    };
    stages.push(
        Instance::new(
            names::EPISODES,
            EpisodesStage {
                steps: steps.iter().map(step_name).collect(),
                models,
                sets,
                evaluations,
                isolation,
            },
        )
        .published(),
    );
    Ok(stages)
}

/// The titles of an assembly's models and sets, which speak of all its parts.
pub(super) fn assembly_titles(
    ev: &EvaluateSpec,
) -> Result<(Vec<report::Titled>, Vec<report::Titled>)> {
    titles(ev, "every part")
}
