//! `sweep-report`: one report over every variant of a sweep, an aggregate stage whose inputs
//! are each variant's `report` (and `finetune`, for its curves), for an assembly each step's
//! and its `episodes`; published to `reports/<experiment>/`.

use anyhow::{Context as _, Result};
use serde::Serialize;
use serde_json::Value as Json;

use super::episodes::{EpisodesEntry, EpisodesOutput};
use super::report::{ReportOutput, Titled};
use crate::engine::{Context, Declared, Input, Output, Stage};
use crate::evaluate::Criterion;
use crate::model::job::TrainedOutput;
use crate::report::sweep::{self, Built, Outcome, Row, VariantResult};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "sweep-report";

/// A variant as the sweep report reads it.
#[derive(Clone, Debug)]
pub struct SweepMember {
    /// The label prefix of its stage instances: `experiment[crop_size=64]`, or an assembly's
    /// step's `experiment[crop_size=64]@peg`.
    pub label: String,
    /// The sweep's variant it belongs to (an assembly's, for its steps and its episodes).
    pub variant: String,
    pub assignments: Vec<(String, Json)>,
    /// Its report and finetune instances, where it has them.
    pub report_task: Option<String>,
    pub finetune_task: Option<String>,
    /// For a whole assembly: its episodes, whose rows take the models' and sets' titles.
    pub episodes: Option<SweepEpisodes>,
}

#[derive(Clone, Debug)]
pub struct SweepEpisodes {
    pub task: String,
    pub models: Vec<Titled>,
    pub sets: Vec<Titled>,
}

#[derive(Declared)]
pub struct SweepReportStage {
    /// The experiment's name (its file's stem): the page's title.
    pub experiment: String,
    /// The variants: their reports enter as inputs, in order.
    #[key(inputs_with = member_inputs, flatten, with = members_key)]
    pub members: Vec<SweepMember>,
}

/// The members as the key covers them.
#[derive(Serialize)]
struct MembersKey<'a> {
    /// Each variant's label and swept values.
    members: Vec<(&'a str, &'a [(String, Json)])>,
    /// The titles of the whole assemblies' rows, by member.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    episodes: Vec<(usize, &'a [Titled], &'a [Titled])>,
}

fn members_key(members: &[SweepMember]) -> MembersKey<'_> {
    MembersKey {
        members: (members.iter())
            .map(|m| (m.label.as_str(), m.assignments.as_slice()))
            .collect(),
        episodes: (members.iter().enumerate())
            .filter_map(|(i, m)| {
                let e = m.episodes.as_ref()?;
                Some((i, e.models.as_slice(), e.sets.as_slice()))
            })
            .collect(),
    }
}

/// Each member's report, fine-tune and episodes where it has them.
fn member_inputs(members: &[SweepMember]) -> Vec<Input> {
    let mut inputs = Vec::new();
    for (i, m) in members.iter().enumerate() {
        if let Some(t) = &m.report_task {
            inputs.push(Input::of_variant(&report_role(i), &m.label, t));
        }
        if let Some(t) = &m.finetune_task {
            inputs.push(Input::of_variant(&finetune_role(i), &m.label, t));
        }
        if let Some(e) = &m.episodes {
            inputs.push(Input::of_variant(&episodes_role(i), &m.label, &e.task));
        }
    }
    inputs
}

fn report_role(i: usize) -> String {
    format!("report.{i}")
}

fn finetune_role(i: usize) -> String {
    format!("finetune.{i}")
}

fn episodes_role(i: usize) -> String {
    format!("episodes.{i}")
}

/// A whole assembly's rows: per set and model, the episodes that built it under each criterion.
fn assembly_rows(entries: &[EpisodesEntry], e: &SweepEpisodes) -> Result<Vec<Row>> {
    let rate = |set: &Titled, model: &Titled, criterion: Criterion| {
        entries
            .iter()
            .find(|x| x.set == set.name && x.model == model.name && x.criterion == criterion)
            .map(|x| x.episodes.assembly)
            .with_context(|| {
                format!(
                    "no episodes of `{}` on `{}`, {}",
                    model.name,
                    set.name,
                    criterion.name()
                )
            })
    };
    let mut rows = Vec::new();
    for set in &e.sets {
        for model in &e.models {
            if !entries
                .iter()
                .any(|x| x.set == set.name && x.model == model.name)
            {
                continue;
            }
            rows.push(Row {
                set_name: set.name.clone(),
                model_name: model.name.clone(),
                set: set.title.clone(),
                model: model.title.clone(),
                outcome: Outcome::Assemblies(
                    Criterion::all()
                        .into_iter()
                        .map(|c| Ok((c, rate(set, model, c)?)))
                        .collect::<Result<_>>()?,
                ),
                sheet: None,
            });
        }
    }
    Ok(rows)
}

impl Stage for SweepReportStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn expected_seconds(&self) -> f64 {
        1.0
    }
    fn version(&self) -> u32 {
        // 2: figures of small multiples (a panel per set and criterion) over categorical axes,
        //    legends below the panels, short labels; the page checks its plots' layout.
        // 3: the variants' contact sheets as evaluate 6 draws them.
        // 4: every criterion's columns and panels, the dynamic one's too.
        4
    }
    fn outputs(&self) -> Vec<String> {
        [sweep::MARKDOWN, sweep::CSV, sweep::HTML, sweep::PLOTS]
            .map(String::from)
            .to_vec()
    }
    fn partial(&self) -> bool {
        true
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let mut variants = Vec::with_capacity(self.members.len());
        for (i, m) in self.members.iter().enumerate() {
            let episodes = m.episodes.as_ref().zip(ctx.try_input(&episodes_role(i)));
            let built = match (ctx.try_input(&report_role(i)), episodes) {
                (_, Some((e, dir))) => Some(Built {
                    rows: assembly_rows(&EpisodesOutput::at(dir).entries()?, e)?,
                    curve: None,
                }),
                (None, None) => None,
                (Some(dir), None) => {
                    let report = ReportOutput::at(dir);
                    let rows = report
                        .summaries()?
                        .into_iter()
                        .map(|e| Row {
                            sheet: Some(report.sheet_file(&e.model, &e.set)),
                            set_name: e.set.clone(),
                            model_name: e.model.clone(),
                            set: e.set_title,
                            model: e.model_title,
                            outcome: Outcome::Trials(e.summary),
                        })
                        .collect();
                    let curve = match ctx.try_input(&finetune_role(i)) {
                        None => None,
                        Some(dir) => Some(
                            TrainedOutput::at(dir)
                                .curves()?
                                .epochs
                                .iter()
                                .map(|e| (e.epoch as f64, e.val.loss, e.val.balanced_accuracy))
                                .collect(),
                        ),
                    };
                    Some(Built { rows, curve })
                }
            };
            variants.push(VariantResult {
                label: m.label.clone(),
                variant: m.variant.clone(),
                assignments: m.assignments.clone(),
                built,
            });
        }
        let missing = sweep::missing(&variants);
        if !missing.is_empty() {
            ctx.log(format!("not built yet: {}", missing.join(", ")));
        }
        sweep::write(ctx.out_dir(), &self.experiment, &variants)?;
        Ok(())
    }
}
