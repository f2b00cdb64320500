//! `episodes`: an assembly built as a robot would build it, from every step's evaluation of
//! every model on every set (`evaluate::episode`): the assembly's own row beside each step's,
//! under every criterion, published to `reports/<experiment>/`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};

use super::evaluate::EvaluationOutput;
use super::isolation::{self, IsolationOutput};
use super::report::{Titled, recording_name};
use crate::artifact::Record;
use crate::engine::{Context, Declared, Output, Stage, Upstream};
use crate::evaluate::episode::{Episodes, episodes};
use crate::evaluate::{Criterion, Rate};
use crate::recording::chain_episodes;

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "episodes";

/// `episodes.json` and the table `episodes.md`.
pub struct EpisodesOutput {
    dir: PathBuf,
}

impl Output for EpisodesOutput {
    fn at(dir: &Path) -> Self {
        EpisodesOutput {
            dir: dir.to_path_buf(),
        }
    }
}

/// A model's episodes on a set under one criterion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodesEntry {
    pub model: String,
    pub set: String,
    pub criterion: Criterion,
    /// Each step's own task rate on the set, every frame counted.
    pub alone: Vec<(String, Rate)>,
    pub episodes: Episodes,
}

impl EpisodesOutput {
    const RECORD: Record<Vec<EpisodesEntry>> =
        Record::new("episodes.json", "the episodes of an assembly");
    const TABLE: &'static str = "episodes.md";

    /// Where a model's episodes on a set are recorded, on one time line (`recording::chain`).
    pub fn recording(&self, model: &str, set: &str) -> PathBuf {
        self.dir.join(recording_name(model, set))
    }

    pub fn entries(&self) -> Result<Vec<EpisodesEntry>> {
        Self::RECORD.read(&self.dir)
    }

    /// The tables, as Markdown.
    pub fn table(&self) -> Result<String> {
        let path = self.dir.join(Self::TABLE);
        std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read the episodes' tables {}", path.display()))
    }
}

/// Each model's whole assemblies built on each set under each criterion, for `runs`.
pub fn metrics(out: &Path) -> Result<Vec<(String, String)>> {
    Ok(EpisodesOutput::at(out)
        .entries()?
        .iter()
        .map(|e| {
            (
                format!(
                    "{} on {}, {}: whole assemblies",
                    e.model,
                    e.set,
                    e.criterion.name()
                ),
                super::report::rate_cell(&e.episodes.assembly),
            )
        })
        .collect())
}

#[derive(Clone, Debug, Declared)]
pub struct EpisodesStage {
    /// Each step's part name, in assembly order.
    pub steps: Vec<String>,
    pub models: Vec<Titled>,
    pub sets: Vec<Titled>,
    /// Every step's evaluation of every model on every set, by the step's, the model's and the
    /// set's names, under the role [`evaluation_role`]: a step's own model's in the step's
    /// variant, a model over every step's among the assembly's own stages.
    #[key(input)]
    pub evaluations: BTreeMap<(String, String, String), Upstream<EvaluationOutput>>,
    /// With `label.compare_isolated`, each step's isolation comparison in step order, under the
    /// role [`isolation_role`], tabled first; the key says whether.
    #[key(input, rename = "isolation", with = has_any)]
    pub isolation: Vec<Upstream<IsolationOutput>>,
}

fn has_any<T>(list: &[T]) -> bool {
    !list.is_empty()
}

/// The role of a step's isolation comparison among the episodes' inputs.
pub fn isolation_role(step: &str) -> String {
    format!("{step}.isolation")
}

/// The role of a step's evaluation of a model on a set among the episodes' inputs.
pub fn evaluation_role(step: &str, model: &str, set: &str) -> String {
    format!("{step}.{model}.{set}")
}

impl Stage for EpisodesStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn version(&self) -> u32 {
        // 2: each step's isolation comparison.
        // 3: the episodes recorded on one time line per model and set.
        // 4: the isolation table's legend.
        // 5: every criterion's columns and stops (the dynamic one's too); the recorded
        //    episodes are the robot's under the dynamic criterion.
        5
    }
    fn outputs(&self) -> Vec<String> {
        let recordings = self
            .sets
            .iter()
            .flat_map(|s| self.models.iter().map(|m| recording_name(&m.name, &s.name)));
        [
            EpisodesOutput::RECORD.declared(),
            EpisodesOutput::TABLE.to_string(),
        ]
        .into_iter()
        .chain(recordings)
        .collect()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let mut entries = Vec::new();
        for s in &self.sets {
            for m in &self.models {
                let evaluations: Vec<EvaluationOutput> = (self.steps.iter())
                    .map(|step| {
                        let which = (step.clone(), m.name.clone(), s.name.clone());
                        let evaluation = self.evaluations.get(&which).with_context(|| {
                            format!("no evaluation of {} on {} at {step}", m.name, s.name)
                        })?;
                        ctx.read(evaluation)
                    })
                    .collect::<Result<_>>()?;
                let mut trials = Vec::new();
                for (step, evaluation) in self.steps.iter().zip(&evaluations) {
                    trials.push((step.clone(), evaluation.record()?.trials));
                }
                let recordings: Vec<PathBuf> = evaluations
                    .iter()
                    .map(EvaluationOutput::recording)
                    .collect();
                for criterion in Criterion::all() {
                    let alone = trials
                        .iter()
                        .map(|(step, t)| {
                            let ok = t
                                .iter()
                                .filter(|t| {
                                    let v = t.verdict(criterion);
                                    v.pick && v.place
                                })
                                .count();
                            (step.clone(), Rate::new(ok, t.len()))
                        })
                        .collect();
                    let built = episodes(&trials, criterion)?;
                    if criterion == Criterion::EXECUTED {
                        // The robot's episodes: the steps each attempted, the one it stopped
                        // at included.
                        let attempted: Vec<usize> = built
                            .episodes
                            .iter()
                            .map(|ep| ep.placed + usize::from(ep.failed_at.is_some()))
                            .collect();
                        let out = EpisodesOutput::at(ctx.out_dir()).recording(&m.name, &s.name);
                        std::fs::create_dir_all(out.parent().expect("in the recordings folder"))?;
                        let messages = chain_episodes(&recordings, &attempted, &out)?;
                        ctx.log(format!(
                            "recording of {} on {}: {} episodes, {messages} messages",
                            m.name,
                            s.name,
                            attempted.len()
                        ));
                    }
                    entries.push(EpisodesEntry {
                        model: m.name.clone(),
                        set: s.name.clone(),
                        criterion,
                        alone,
                        episodes: built,
                    });
                }
            }
        }
        let mut md = String::new();
        if !self.isolation.is_empty() {
            md.push_str(
                "### What the assembly order takes away\n\nEach step's pick grasps labelled in \
                 its place scene (the fixture and the parts placed before) and with the part \
                 alone in its assembled pose (the paper's GraspIt! setup):\n\n",
            );
            md.push_str(isolation::HEAD);
            for (i, (step, isolation)) in self.steps.iter().zip(&self.isolation).enumerate() {
                let cost = ctx.read(isolation)?.cost()?;
                md.push_str(&isolation::row(&format!("{}: {step}", i + 1), &cost));
            }
            md.push('\n');
            md.push_str(isolation::LEGEND);
        }
        md.push_str(&table(&entries, &self.models, &self.sets));
        let out = EpisodesOutput::at(ctx.out_dir());
        std::fs::write(out.dir.join(EpisodesOutput::TABLE), md)?;
        EpisodesOutput::RECORD.write(&out.dir, &entries)
    }
}

fn cell(r: &Rate) -> String {
    format!(
        "{:.2} [{:.2}, {:.2}] ({}/{})",
        r.rate, r.ci95[0], r.ci95[1], r.successes, r.trials
    )
}

/// Per set, a row per step (its own task rate) and the assembly's row (whole assemblies
/// built), a column per model and criterion; where the episodes stopped below.
fn table(entries: &[EpisodesEntry], models: &[Titled], sets: &[Titled]) -> String {
    let mut md = String::new();
    let criteria = Criterion::all();
    for s in sets {
        let of = |m: &Titled, c: Criterion| {
            entries
                .iter()
                .find(|e| e.model == m.name && e.set == s.name && e.criterion == c)
                .expect("an entry per model, set and criterion")
        };
        let _ = writeln!(md, "### {}\n", s.title);
        let mut head = "| task success |".to_string();
        let mut rule = "|---|".to_string();
        for m in models {
            for &c in &criteria {
                let _ = write!(head, " {} ({}) |", m.title, c.name());
                rule.push_str("---|");
            }
        }
        let _ = writeln!(md, "{head}\n{rule}");
        let steps = &of(&models[0], criteria[0]).alone;
        for (i, (step, _)) in steps.iter().enumerate() {
            let mut row = format!("| step {}: {step}, alone |", i + 1);
            for m in models {
                for &c in &criteria {
                    let _ = write!(row, " {} |", cell(&of(m, c).alone[i].1));
                }
            }
            let _ = writeln!(md, "{row}");
        }
        let mut row = "| **the assembly** (every step, in order) |".to_string();
        for m in models {
            for &c in &criteria {
                let _ = write!(row, " **{}** |", cell(&of(m, c).episodes.assembly));
            }
        }
        let _ = writeln!(md, "{row}\n");
        for m in models {
            for &c in &criteria {
                let stops: Vec<String> = of(m, c)
                    .episodes
                    .failed_at
                    .iter()
                    .map(|(step, n)| format!("{n} at `{step}`"))
                    .collect();
                if !stops.is_empty() {
                    let _ = writeln!(
                        md,
                        "{} ({}): episodes stopped {}.",
                        m.title,
                        c.name(),
                        stops.join(", ")
                    );
                }
            }
        }
        md.push('\n');
    }
    md
}
