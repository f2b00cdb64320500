//! A sweep's aggregates: its report over every variant, an assembly's steps and episodes
//! counted as members of their own.

use anyhow::{Result, bail};
use serde_json::Value as Json;

use super::names;
use super::over_steps::assembly_titles;
use crate::engine::Instance;
use crate::engine::stage::SweepVariant;
use crate::load::VariantLabel;
use crate::stages::{Experiment, SweepEpisodes, SweepMember, SweepReportStage};

/// The swept value that tells an assembly's steps apart in a sweep's report, and its value for
/// the whole assembly.
const STEP_AXIS: &str = "step";
const WHOLE_ASSEMBLY: &str = "the assembly";

pub(super) fn aggregates(sweep: &[SweepVariant<'_, Experiment>]) -> Result<Vec<Instance>> {
    let has = |v: &SweepVariant<'_, Experiment>, name: &str| {
        v.stages
            .iter()
            .any(|s| s.name == name)
            .then(|| name.to_string())
    };
    // `v`'s own stages, as the `i`th member, of `of`, the sweep's variant.
    let member = |i: usize,
                  v: &SweepVariant<'_, Experiment>,
                  of: &SweepVariant<'_, Experiment>,
                  step: Option<&str>| {
        let assignments = match step {
            None => v.assignments.to_vec(),
            Some(step) => (v.assignments.iter().cloned())
                .chain([(STEP_AXIS.to_string(), Json::from(step))])
                .collect(),
        };
        let (report, finetune) = (has(v, names::REPORT), has(v, names::FINETUNE));
        SweepMember::new(
            i,
            v.label,
            of.label,
            assignments,
            report.as_deref(),
            finetune.as_deref(),
        )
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
            members.push(member(members.len(), v, v, None));
            continue;
        }
        for p in &v.parts {
            let step = p.part.expect("a variant's parts have names");
            members.push(member(members.len(), p, v, Some(step)));
        }
        if let (Some(task), Some(ev)) = (has(v, names::EPISODES), &v.experiment.evaluate) {
            let (models, sets) = assembly_titles(ev)?;
            let i = members.len();
            members.push(SweepMember {
                episodes: Some(SweepEpisodes::new(i, v.label, &task, models, sets)),
                ..member(i, v, v, Some(WHOLE_ASSEMBLY))
            });
        }
    }
    if members
        .iter()
        .all(|m| m.report.is_none() && m.episodes.is_none())
    {
        return Ok(Vec::new());
    }
    let experiment = VariantLabel::parse(sweep[0].label).0.stem();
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
