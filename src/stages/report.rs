//! `report`: the paper's tables (Markdown and CSV), each set's contact sheets and recordings,
//! from every model's evaluation on every set.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};

use super::evaluate::EvaluationOutput;
use crate::artifact::Record;
use crate::engine::{Context, Declared, Output, Stage, Upstream};
use crate::evaluate::Summary;
use crate::report::{self, Reference, Row, Table};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "report";

/// The report's output folder, which the CLI copies to `reports/<experiment>/` as it is:
/// `tables.md`, `index.html`, `tables.csv`, `summary.json`, each set's contact sheets under `sheets/` and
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
    /// The tables and the contact sheets as one page for a browser.
    pub const PAGE: &'static str = "index.html";
    const SUMMARY: Record<Vec<SummaryEntry>> =
        Record::new("summary.json", "the summary of a report stage");
    const SHEETS: &'static str = "sheets";

    /// Every model's summary on every set, in the tables' order.
    pub fn summaries(&self) -> Result<Vec<SummaryEntry>> {
        Self::SUMMARY.read(&self.dir)
    }

    /// The tables in Markdown, `tables.csv` beside them, and the page for a browser.
    pub fn tables_file(&self) -> PathBuf {
        self.dir.join(Self::TABLES_MD)
    }

    pub fn csv_file(&self) -> PathBuf {
        self.dir.join(Self::TABLES_CSV)
    }

    pub fn page_file(&self) -> PathBuf {
        self.dir.join(Self::PAGE)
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
        self.dir.join(recording_name(model, set))
    }
}

/// Each model's task success on each set under each criterion, for `runs`.
pub fn metrics(out: &Path) -> Result<Vec<(String, String)>> {
    let mut metrics = Vec::new();
    for entry in ReportOutput::at(out).summaries()? {
        for (criterion, rates) in &entry.summary.rates {
            metrics.push((
                format!("{} on {}, {}", entry.model, entry.set, criterion.name()),
                rate_cell(&rates.task),
            ));
        }
    }
    Ok(metrics)
}

/// A rate as `runs` shows it: `0.90 (18/20)`.
pub(super) fn rate_cell(r: &crate::stats::Rate) -> String {
    format!("{:.2} ({}/{})", r.rate, r.successes, r.trials)
}

/// The folder of a published output's recordings (a report's, an assembly's episodes').
pub(super) const RECORDINGS: &str = "recordings";

/// A model's recording on a set, relative to the output folder.
pub(super) fn recording_name(model: &str, set: &str) -> String {
    format!("{RECORDINGS}/{model}.{set}.mcap")
}

/// A stored file under a second name: a hard link, since the store never changes a file in
/// place (recordings run to megabytes); a copy across file systems.
fn link_or_copy(from: &Path, to: &Path) -> Result<()> {
    if std::fs::hard_link(from, to).is_err() {
        std::fs::copy(from, to).with_context(|| format!("copying {}", from.display()))?;
    }
    Ok(())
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
    /// Left out when empty, so that a set without the paper's numbers keeps the key text of its
    /// report.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub paper: BTreeMap<String, Reference>,
}

/// `report`: the tables, one per evaluation set with a row per model; the CLI copies them to
/// `reports/<experiment>/`.
#[derive(Clone, Debug, Declared)]
pub struct ReportStage {
    pub models: Vec<Titled>,
    pub sets: Vec<ReportSet>,
    /// Each model's evaluation on each set, by the model's and the set's names, under the role
    /// [`evaluation_role`].
    #[key(input)]
    pub evaluations: BTreeMap<(String, String), Upstream<EvaluationOutput>>,
}

/// The role of a model's evaluation on a set among the report's inputs.
pub fn evaluation_role(model: &str, set: &str) -> String {
    format!("{model}.{set}")
}

impl Stage for ReportStage {
    fn kind(&self) -> &'static str {
        KIND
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
        // 7: index.html, the tables as a page.
        // 8: the dynamic criterion's columns and failures.
        8
    }
    fn outputs(&self) -> Vec<String> {
        let tables = [
            ReportOutput::TABLES_MD.to_string(),
            ReportOutput::PAGE.to_string(),
            ReportOutput::TABLES_CSV.to_string(),
            ReportOutput::SUMMARY.declared(),
        ];
        let per_evaluation = self.sets.iter().flat_map(|s| {
            self.models.iter().flat_map(|m| {
                [
                    ReportOutput::sheet(&m.name, &s.set.name),
                    recording_name(&m.name, &s.set.name),
                ]
            })
        });
        tables.into_iter().chain(per_evaluation).collect()
    }
    fn partial(&self) -> bool {
        true
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let out = ctx.out_dir().to_path_buf();
        std::fs::create_dir_all(out.join(ReportOutput::SHEETS))?;
        std::fs::create_dir_all(out.join(RECORDINGS))?;
        let mut summaries = Vec::new();
        // Only a partial report (`orchestrate report` beside a failed or unbuilt evaluation)
        // lacks any: it tables the rest and names these.
        let mut not_built = Vec::new();
        for s in &self.sets {
            for m in &self.models {
                let evaluation = (self.evaluations)
                    .get(&(m.name.clone(), s.set.name.clone()))
                    .and_then(|e| ctx.try_read(e));
                let Some(evaluation) = evaluation else {
                    not_built.push(format!("{} on {}", m.title, s.set.title));
                    continue;
                };
                let sheet = ReportOutput::sheet(&m.name, &s.set.name);
                std::fs::copy(evaluation.sheet(), out.join(&sheet))
                    .with_context(|| format!("copying {}", evaluation.sheet().display()))?;
                let recording = out.join(recording_name(&m.name, &s.set.name));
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
        let mut markdown = report::markdown(&tables);
        if !not_built.is_empty() {
            markdown += &format!(
                "\n**Not built yet**: {}. This report is partial; `orchestrate report` lists \
                 what stops them.\n",
                not_built.join("; ")
            );
        }
        std::fs::write(
            out.join(ReportOutput::PAGE),
            report::html_page("Task success of every model on every set", &markdown),
        )?;
        std::fs::write(out.join(ReportOutput::TABLES_MD), markdown)?;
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
