//! `sweep-report`: one report over every variant of a sweep, an aggregate stage whose inputs
//! are each variant's `report` (and `finetune`, for its curves), for an assembly each step's
//! and its `episodes`; published to `reports/<experiment>/`.

use anyhow::{Context as _, Result};
use serde::Serialize;
use serde_json::Value as Json;

use super::episodes::{EpisodesEntry, EpisodesOutput};
use super::report::{ReportOutput, Titled};
use crate::engine::{Context, Declared, Input, Inputs, Stage, Upstream};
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
    /// Its report and fine-tune, where it has them.
    pub report: Option<Upstream<ReportOutput>>,
    pub finetune: Option<Upstream<TrainedOutput>>,
    /// For a whole assembly: its episodes, whose rows take the models' and sets' titles.
    pub episodes: Option<SweepEpisodes>,
}

impl SweepMember {
    /// The `i`th member of variant `variant`: its instances `report` and `finetune`, where it has
    /// them, under roles of its own.
    pub fn new(
        i: usize,
        label: &str,
        variant: &str,
        assignments: Vec<(String, Json)>,
        report: Option<&str>,
        finetune: Option<&str>,
    ) -> SweepMember {
        SweepMember {
            label: label.to_string(),
            variant: variant.to_string(),
            assignments,
            report: report.map(|t| Upstream::of_variant(&format!("report.{i}"), label, t)),
            finetune: finetune.map(|t| Upstream::of_variant(&format!("finetune.{i}"), label, t)),
            episodes: None,
        }
    }
}

impl Inputs for SweepMember {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        self.report.push_inputs(inputs);
        self.finetune.push_inputs(inputs);
        if let Some(e) = &self.episodes {
            e.episodes.push_inputs(inputs);
        }
    }
}

#[derive(Clone, Debug)]
pub struct SweepEpisodes {
    pub episodes: Upstream<EpisodesOutput>,
    pub models: Vec<Titled>,
    pub sets: Vec<Titled>,
}

impl SweepEpisodes {
    /// The `i`th member's episodes, instance `task` of variant `label`.
    pub fn new(i: usize, label: &str, task: &str, models: Vec<Titled>, sets: Vec<Titled>) -> Self {
        SweepEpisodes {
            episodes: Upstream::of_variant(&format!("episodes.{i}"), label, task),
            models,
            sets,
        }
    }
}

#[derive(Declared)]
pub struct SweepReportStage {
    /// The experiment's name (its file's stem): the page's title.
    pub experiment: String,
    /// The variants: their reports enter as inputs, in order.
    #[key(input, flatten, with = members_key)]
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
        for m in &self.members {
            let episodes =
                (m.episodes.as_ref()).and_then(|e| Some((e, ctx.try_read(&e.episodes)?)));
            let report = m.report.as_ref().and_then(|r| ctx.try_read(r));
            let built = match (report, episodes) {
                (_, Some((e, episodes))) => Some(Built {
                    rows: assembly_rows(&episodes.entries()?, e)?,
                    curve: None,
                }),
                (None, None) => None,
                (Some(report), None) => {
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
                    let curve = match m.finetune.as_ref().and_then(|f| ctx.try_read(f)) {
                        None => None,
                        Some(trained) => Some(
                            trained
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
