//! A sweep's report: every variant's task rates with their Wilson intervals under every
//! criterion, the swept values as columns, as Markdown, CSV and one self-contained HTML page
//! (plots inlined as SVG, contact sheets as data URIs: the page makes no request).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde_json::Value as Json;

use super::grid::{Grid, GridRow};
use super::{RATE_COLUMNS, cell, csv_text, field_strs, rate_fields, rate_record};
use crate::evaluate::{Criterion, Rate, Summary};

mod charts;
mod page;

pub use charts::charts;
pub use page::html;

/// The swept key whose variants are replicates of one setting (the experiment's `replicate`):
/// the report pools them.
pub const REPLICATE: &str = "replicate";

/// One variant of the sweep and, when it is built, what it gave.
pub struct VariantResult {
    /// `experiment[crop_size=64]`, or an assembly's step `experiment[crop_size=64]@peg`.
    pub label: String,
    /// The variant of the sweep it belongs to: its label, or for an assembly's step and its
    /// whole row, the assembly's.
    pub variant: String,
    pub assignments: Vec<(String, Json)>,
    /// None: not built yet.
    pub built: Option<Built>,
}

/// A fine-tune's held-out curve: `(epoch, loss, balanced accuracy)`.
pub type Curve = Vec<(f64, f64, f64)>;

pub struct Built {
    /// A row per evaluation set and model, in the variant's table order.
    pub rows: Vec<Row>,
    pub curve: Option<Curve>,
}

pub struct Row {
    /// The set's and the model's names in the experiment (`same-camera`, `finetuned`): the
    /// figures' short labels.
    pub set_name: String,
    pub model_name: String,
    /// Their titles, for the tables.
    pub set: String,
    pub model: String,
    pub outcome: Outcome,
    /// The contact sheet of the trials, a PNG file.
    pub sheet: Option<std::path::PathBuf>,
}

/// What a row measured.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// An evaluation's trials: the task, the pick and the place.
    Trials(Summary),
    /// Whole assemblies built, an episode counted when every step succeeded: a task rate per
    /// criterion, with no pick or place of its own.
    Assemblies(BTreeMap<Criterion, Rate>),
}

impl Outcome {
    pub fn task(&self, criterion: Criterion) -> &Rate {
        static UNJUDGED: Rate = Rate {
            successes: 0,
            trials: 0,
            rate: 0.0,
            ci95: [0.0, 1.0],
        };
        match self {
            Outcome::Trials(s) => &s.rates(criterion).task,
            Outcome::Assemblies(by) => by.get(&criterion).unwrap_or(&UNJUDGED),
        }
    }

    /// The pick and the place rates, which only trials have.
    pub fn pick_place(&self, criterion: Criterion) -> Option<(&Rate, &Rate)> {
        match self {
            Outcome::Trials(s) => {
                let r = s.rates(criterion);
                Some((&r.pick, &r.place))
            }
            Outcome::Assemblies(_) => None,
        }
    }

    /// The cells of a table's pick and place columns under `criterion`.
    fn pick_place_cells(&self, criterion: Criterion) -> [String; 2] {
        match self.pick_place(criterion) {
            Some((pick, place)) => [cell(pick), cell(place)],
            None => ["-".to_string(), "-".to_string()],
        }
    }

    /// Its CSV records, one per criterion and measure.
    fn fields(&self) -> Vec<[String; 7]> {
        match self {
            Outcome::Trials(s) => rate_fields(s),
            Outcome::Assemblies(_) => Criterion::all()
                .iter()
                .map(|&c| rate_record(c, "task", self.task(c)))
                .collect(),
        }
    }
}

/// The columns of a variant's row after its swept values: the set, the model, the task
/// under every criterion, then the pick and the place under the paper's.
pub(super) fn variant_header() -> Vec<String> {
    let mut header = vec!["Set".to_string(), "Model".to_string()];
    header.extend(
        Criterion::all()
            .iter()
            .map(|c| format!("Task, {}", c.name())),
    );
    header.extend([
        "Pick, geometric".to_string(),
        "Place, geometric".to_string(),
    ]);
    header
}

/// A row's cells under [`variant_header`].
pub(super) fn variant_cells(r: &Row) -> Vec<String> {
    let mut cells = vec![r.set.clone(), r.model.clone()];
    cells.extend(Criterion::all().iter().map(|&c| cell(r.outcome.task(c))));
    cells.extend(r.outcome.pick_place_cells(Criterion::GEOMETRIC));
    cells
}

/// The swept keys, in the sweep's order (the first variant's).
fn axes(variants: &[VariantResult]) -> Vec<&str> {
    variants
        .first()
        .map(|v| v.assignments.iter().map(|(k, _)| k.as_str()).collect())
        .unwrap_or_default()
}

/// A file-name-safe form of a key or title.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect::<String>()
        .split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

fn value_text(v: &Json) -> String {
    match v {
        Json::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The variants not built yet, by label.
pub fn missing(variants: &[VariantResult]) -> Vec<&str> {
    variants
        .iter()
        .filter(|v| v.built.is_none())
        .map(|v| v.label.as_str())
        .collect()
}

/// How many variants the sweep has and how many are built: an assembly's steps and its whole
/// row are one variant, built when all are.
fn counts(variants: &[VariantResult]) -> (usize, usize) {
    let mut seen: Vec<(&str, bool)> = Vec::new();
    for v in variants {
        let name = v.variant.as_str();
        match seen.iter_mut().find(|(n, _)| *n == name) {
            Some((_, built)) => *built &= v.built.is_some(),
            None => seen.push((name, v.built.is_some())),
        }
    }
    (seen.len(), seen.iter().filter(|(_, b)| *b).count())
}

/// One setting's task rate pooled over its built replicates.
pub struct Pooled {
    /// The other swept keys and their values.
    pub setting: Vec<(String, Json)>,
    pub set: String,
    pub model: String,
    pub replicates: usize,
    /// Per criterion, in [`Criterion::all`]'s order: the task rate over every replicate's
    /// trials, and the lowest and highest replicate's rate.
    pub task: Vec<(Rate, [f64; 2])>,
}

/// Whether two rows are one evaluation's trials (a shared artifact): equal summaries, down to
/// the spread of the chosen grasps' predicted qualities, which independent trainings do not
/// repeat.
fn same_trials(a: &Row, b: &Row) -> bool {
    a.outcome == b.outcome
}

/// The settings of a sweep over `replicate`, each pooled over its replicates, in the order the
/// variants first show them; none when `replicate` is not swept.
pub fn pooled(variants: &[VariantResult]) -> Vec<Pooled> {
    if !axes(variants).contains(&REPLICATE) {
        return Vec::new();
    }
    let mut groups: Vec<(Vec<(String, Json)>, &Row, Vec<&Row>)> = Vec::new();
    for v in variants {
        let Some(b) = &v.built else { continue };
        let setting: Vec<(String, Json)> = v
            .assignments
            .iter()
            .filter(|(k, _)| k != REPLICATE)
            .cloned()
            .collect();
        for r in &b.rows {
            match groups
                .iter_mut()
                .find(|(s, first, _)| *s == setting && first.set == r.set && first.model == r.model)
            {
                // A model the replicate does not change (the base) gives every replicate the
                // same trials: they count once.
                Some((_, _, rows)) if rows.iter().any(|x| same_trials(x, r)) => {}
                Some((_, _, rows)) => rows.push(r),
                None => groups.push((setting.clone(), r, vec![r])),
            }
        }
    }
    groups
        .into_iter()
        .map(|(setting, first, rows)| Pooled {
            setting,
            set: first.set.clone(),
            model: first.model.clone(),
            replicates: rows.len(),
            task: Criterion::all()
                .iter()
                .map(|&c| {
                    let each: Vec<&Rate> = rows.iter().map(|r| r.outcome.task(c)).collect();
                    let pooled = Rate::new(
                        each.iter().map(|r| r.successes).sum(),
                        each.iter().map(|r| r.trials).sum(),
                    );
                    let lo = each.iter().map(|r| r.rate).fold(f64::INFINITY, f64::min);
                    let hi = each
                        .iter()
                        .map(|r| r.rate)
                        .fold(f64::NEG_INFINITY, f64::max);
                    (pooled, [lo, hi])
                })
                .collect(),
        })
        .collect()
}

/// The pooled table.
fn pooled_table(pooled: &[Pooled]) -> Grid {
    let mut header: Vec<String> = pooled
        .first()
        .map(|p| p.setting.iter().map(|(k, _)| k.clone()).collect())
        .unwrap_or_default();
    header.extend(["Set", "Model", "Replicates"].map(String::from));
    for c in Criterion::all() {
        header.push(format!("Task, {}, pooled", c.name()));
        header.push(format!("Replicates' {} range", c.name()));
    }
    let rows = pooled
        .iter()
        .map(|p| {
            let mut row: Vec<String> = p.setting.iter().map(|(_, x)| value_text(x)).collect();
            row.extend([p.set.clone(), p.model.clone(), p.replicates.to_string()]);
            for (rate, [lo, hi]) in &p.task {
                row.push(cell(rate));
                row.push(format!("{lo:.2} - {hi:.2}"));
            }
            GridRow::Cells(row)
        })
        .collect();
    Grid { header, rows }
}

/// Every variant's rows under its swept values (a variant not built yet: one row that says so).
fn variants_table(variants: &[VariantResult]) -> Grid {
    let mut header: Vec<String> = axes(variants).iter().map(|a| a.to_string()).collect();
    header.extend(variant_header());
    let mut rows = Vec::new();
    for v in variants {
        let values: Vec<String> = v.assignments.iter().map(|(_, x)| value_text(x)).collect();
        match &v.built {
            None => rows.push(GridRow::Note {
                lead: values,
                note: "not built yet",
            }),
            Some(b) => {
                rows.extend(b.rows.iter().map(|r| {
                    GridRow::Cells(values.iter().cloned().chain(variant_cells(r)).collect())
                }))
            }
        }
    }
    Grid { header, rows }
}

const POOLED_NOTE: &str = "Pooled: the successes and trials of every replicate of a setting \
     (the same evaluation frames, other training frames and fine-tune seeds), with the 95% \
     Wilson interval of the pool; the range is the lowest and the highest replicate's rate. A \
     model the replicate does not change (the base: one evaluation shared by every replicate) \
     counts its trials once, as one replicate.";

pub fn markdown(experiment: &str, variants: &[VariantResult]) -> String {
    let (all, built) = counts(variants);
    let mut out = format!("## {experiment}: {all} variants, {built} built\n\n");
    let pooled = pooled(variants);
    if !pooled.is_empty() {
        let _ = writeln!(out, "### Pooled over replicates\n");
        out.push_str(&pooled_table(&pooled).markdown());
        let _ = writeln!(out, "\n{POOLED_NOTE}\n\n### Every variant\n");
    }
    out.push_str(&variants_table(variants).markdown());
    let missing = missing(variants);
    if !missing.is_empty() {
        let _ = writeln!(out, "\nNot built yet: {}.", missing.join(", "));
    }
    out.push_str(
        "\nRates with successes/trials and 95% Wilson intervals; geometric is the paper's \
         criterion, physical also asks that the closed hand holds the part.\n",
    );
    out
}

pub fn csv(variants: &[VariantResult]) -> String {
    let axes = axes(variants);
    csv_text(|w| {
        let header = ["variant"].into_iter().chain(axes.iter().copied());
        w.write_record(header.chain(["set", "model"]).chain(RATE_COLUMNS))?;
        for v in variants {
            let Some(b) = &v.built else { continue };
            let values: Vec<String> = v.assignments.iter().map(|(_, x)| value_text(x)).collect();
            for r in &b.rows {
                for fields in r.outcome.fields() {
                    let who = [v.label.as_str()].into_iter().chain(field_strs(&values));
                    let whose = who.chain([r.set.as_str(), r.model.as_str()]);
                    w.write_record(whose.chain(field_strs(&fields)))?;
                }
            }
        }
        Ok(())
    })
}

/// Writes `sweep.md`, `sweep.csv`, `index.html` and `plots/` into `dir`; returns the files
/// written, relative to `dir`.
pub fn write(dir: &Path, experiment: &str, variants: &[VariantResult]) -> Result<Vec<String>> {
    let plots_dir = dir.join(PLOTS);
    std::fs::create_dir_all(&plots_dir)?;
    let mut files = vec![MARKDOWN.to_string(), CSV.to_string(), HTML.to_string()];
    let mut inlined = Vec::new();
    for (stem, chart) in charts(variants) {
        let svg = chart.write(&plots_dir.join(&stem))?;
        files.push(format!("{PLOTS}/{stem}.svg"));
        files.push(format!("{PLOTS}/{stem}.png"));
        inlined.push((stem, svg));
    }
    std::fs::write(dir.join(MARKDOWN), markdown(experiment, variants))?;
    std::fs::write(dir.join(CSV), csv(variants))?;
    std::fs::write(dir.join(HTML), html(experiment, variants, &inlined)?)?;
    Ok(files)
}

pub const MARKDOWN: &str = "sweep.md";
pub const CSV: &str = "sweep.csv";
pub const HTML: &str = "index.html";
pub const PLOTS: &str = "plots";

#[cfg(test)]
mod tests {
    use super::charts::{short_name, value_label};
    use super::*;
    use crate::report::plot::PanelKind;
    use crate::report::tests::summary;

    fn variant(crop: i64, placed: Option<usize>) -> VariantResult {
        VariantResult {
            label: format!("e[crop_size={crop}]"),
            variant: format!("e[crop_size={crop}]"),
            assignments: vec![("build.crop_size".into(), Json::from(crop))],
            built: placed.map(|p| Built {
                rows: vec![Row {
                    set_name: "same-camera".into(),
                    model_name: "finetuned".into(),
                    set: "Same camera".into(),
                    model: "Fine-tuned".into(),
                    outcome: Outcome::Trials(summary(p, 20 - p, 20)),
                    sheet: None,
                }],
                curve: Some(vec![(1.0, 0.6, 0.5), (2.0, 0.4, 0.7)]),
            }),
        }
    }

    #[test]
    fn the_table_has_a_column_per_swept_key_and_names_what_is_missing() {
        let variants = [
            variant(64, Some(10)),
            variant(128, Some(18)),
            variant(160, None),
        ];
        let md = markdown("e", &variants);
        assert!(md.contains("| build.crop_size | Set | Model |"), "{md}");
        assert!(
            md.contains("| 128 | Same camera | Fine-tuned | 0.90 (18/20) [0.70, 0.97] |"),
            "{md}"
        );
        assert!(md.contains("| 160 | not built yet |"), "{md}");
        assert!(md.contains("Not built yet: e[crop_size=160]."), "{md}");
        let csv = csv(&variants);
        assert!(
            csv.contains("e[crop_size=64],64,Same camera,Fine-tuned,geometric,task,10,20,0.5000"),
            "{csv}"
        );
        // Two built variants, three criteria, three measures.
        assert_eq!(csv.lines().count(), 1 + 2 * 3 * 3);
    }

    /// An assembly's step (`e[crop_size=64]@peg`) or its whole row (`step: the assembly`).
    fn assembly_row(crop: i64, step: &str, outcome: Option<Outcome>) -> VariantResult {
        // An `@` in the variant's own name is no step.
        let mut v = variant(crop, Some(10));
        v.variant = format!("e@2[crop_size={crop}]");
        v.label = match step {
            "the assembly" => v.variant.clone(),
            _ => format!("{}@{step}", v.variant),
        };
        v.assignments.push(("step".into(), Json::from(step)));
        match outcome {
            Some(o) => v.built.as_mut().unwrap().rows[0].outcome = o,
            None => v.built = None,
        }
        v
    }

    #[test]
    fn an_assembly_counts_as_one_variant_and_its_whole_row_has_no_pick_or_place() {
        let whole = Outcome::Assemblies(BTreeMap::from([
            (Criterion::GEOMETRIC, Rate::new(3, 20)),
            (Criterion::PHYSICAL, Rate::new(1, 20)),
            (Criterion::DYNAMIC, Rate::new(0, 20)),
        ]));
        let variants = [
            assembly_row(64, "block", Some(Outcome::Trials(summary(10, 10, 20)))),
            assembly_row(64, "peg", Some(Outcome::Trials(summary(12, 8, 20)))),
            assembly_row(64, "the assembly", Some(whole.clone())),
            assembly_row(128, "block", Some(Outcome::Trials(summary(9, 11, 20)))),
            assembly_row(128, "peg", None),
            assembly_row(128, "the assembly", None),
        ];
        assert_eq!(counts(&variants), (2, 1));
        let md = markdown("e", &variants);
        assert!(md.starts_with("## e: 2 variants, 1 built"), "{md}");
        assert!(
            md.contains(
                "| 64 | the assembly | Same camera | Fine-tuned | 0.15 (3/20) [0.05, 0.36] | \
                 0.05 (1/20) [0.01, 0.24] | 0.00 (0/20) [0.00, 0.16] | - | - |"
            ),
            "{md}"
        );
        let csv = csv(&variants);
        let whole_rows: Vec<&str> = csv
            .lines()
            .filter(|l| l.contains(",the assembly,"))
            .collect();
        assert_eq!(
            whole_rows,
            [
                "e@2[crop_size=64],64,the assembly,Same camera,Fine-tuned,geometric,task,3,20,0.1500,0.0524,0.3604",
                "e@2[crop_size=64],64,the assembly,Same camera,Fine-tuned,physical,task,1,20,0.0500,0.0089,0.2361",
                "e@2[crop_size=64],64,the assembly,Same camera,Fine-tuned,dynamic,task,0,20,0.0000,0.0000,0.1611",
            ]
        );
        assert_eq!(whole.task(Criterion::PHYSICAL).successes, 1);
        assert!(whole.pick_place(Criterion::GEOMETRIC).is_none());
    }

    #[test]
    fn a_sweep_plots_rate_against_its_values_per_set_and_criterion_and_the_curves() {
        let variants = [variant(64, Some(10)), variant(128, Some(18))];
        let charts = charts(&variants);
        let names: Vec<&str> = charts.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["rate-build-crop-size", "training"]);
        let figure = &charts[0].1;
        assert_eq!(figure.legend, ["finetuned"]);
        let titles: Vec<&str> = figure.panels.iter().map(|p| p.title.as_str()).collect();
        assert_eq!(
            titles,
            [
                "same-camera, geometric",
                "same-camera, physical",
                "same-camera, dynamic"
            ]
        );
        let PanelKind::Categories {
            categories, series, ..
        } = &figure.panels[0].kind
        else {
            panic!("categories")
        };
        assert_eq!(categories, &["64", "128"]);
        assert_eq!(series.len(), 1);
        assert_eq!(series[0].points[1].0, 1.0, "the second category");
        assert_eq!(series[0].points[1].1, 0.9);
        assert_eq!(charts[1].1.legend, ["crop_size=64", "crop_size=128"]);
    }

    /// A 2 x 2 grid over crop size and a mapping switched on or off, a fine-tuned model that
    /// the grid changes and a base that it does not.
    fn grid() -> Vec<VariantResult> {
        let jitter = serde_json::json!({"position_m": 0.15, "target_m": 0.05});
        let mut out = Vec::new();
        for (i, crop) in [64, 128].into_iter().enumerate() {
            for (j, jit) in [Json::Null, jitter.clone()].into_iter().enumerate() {
                let mut v = variant(crop, Some(4 + 3 * i + 5 * j));
                v.assignments.push(("render.camera_jitter".into(), jit));
                let b = v.built.as_mut().unwrap();
                b.rows.push(Row {
                    set_name: "same-camera".into(),
                    model_name: "base".into(),
                    set: "Same camera".into(),
                    model: "Base".into(),
                    outcome: Outcome::Trials(summary(7, 0, 20)),
                    sheet: None,
                });
                out.push(v);
            }
        }
        out
    }

    #[test]
    fn swept_values_read_as_short_labels() {
        let variants = grid();
        assert_eq!(value_label(&variants, 1, &Json::Null), "off");
        assert_eq!(
            value_label(&variants, 1, &variants[1].assignments[1].1),
            "on"
        );
        assert_eq!(value_label(&variants, 0, &Json::from(64)), "64");
        let two = [
            ("a", serde_json::json!({"position_m": 0.1})),
            ("b", serde_json::json!({"position_m": 0.2})),
        ]
        .map(|(l, x)| VariantResult {
            label: l.into(),
            variant: l.into(),
            assignments: vec![("render.camera_jitter".into(), x)],
            built: None,
        });
        assert_eq!(
            value_label(&two, 0, &two[1].assignments[0].1),
            "position_m=0.2"
        );
        assert_eq!(
            short_name(&variants, &variants[1]),
            "crop_size=64, camera_jitter=on"
        );
    }

    #[test]
    fn a_grid_gives_a_line_per_setting_one_for_a_shared_model_and_a_heat_map_per_varying_model() {
        let charts = charts(&grid());
        let names: Vec<&str> = charts.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "rate-build-crop-size",
                "rate-render-camera-jitter",
                "grid-finetuned",
                "training"
            ]
        );
        assert_eq!(
            charts[0].1.legend,
            [
                "finetuned, camera_jitter=off",
                "finetuned, camera_jitter=on",
                "base"
            ]
        );
        let PanelKind::HeatMap {
            columns,
            rows,
            values,
        } = &charts[2].1.panels[0].kind
        else {
            panic!("a heat map")
        };
        assert_eq!(
            (columns.as_slice(), rows.as_slice()),
            (
                &["64".to_string(), "128".into()][..],
                &["off".to_string(), "on".into()][..]
            )
        );
        assert_eq!(values[1][0], Some(0.45), "crop 64, jitter on: 9 of 20");
    }

    fn replicate(crop: i64, r: i64, placed: usize) -> VariantResult {
        let mut v = variant(crop, Some(placed));
        v.assignments.push((REPLICATE.into(), Json::from(r)));
        v
    }

    #[test]
    fn replicates_of_a_setting_are_pooled_with_their_range() {
        let variants = [
            replicate(64, 0, 10),
            replicate(64, 1, 14),
            replicate(64, 2, 12),
            replicate(128, 0, 18),
            replicate(128, 1, 16),
        ];
        let p = pooled(&variants);
        assert_eq!(p.len(), 2);
        assert_eq!(
            p[0].setting,
            vec![("build.crop_size".to_string(), Json::from(64))]
        );
        assert_eq!(p[0].replicates, 3);
        let (rate, range) = &p[0].task[0];
        assert_eq!((rate.successes, rate.trials), (36, 60));
        assert_eq!(*range, [0.5, 0.7]);
        assert_eq!(rate.ci95, crate::evaluate::Rate::new(36, 60).ci95);
        assert_eq!((p[1].task[0].0.successes, p[1].task[0].0.trials), (34, 40));
        let md = markdown("e", &variants);
        assert!(md.contains("### Pooled over replicates"), "{md}");
        assert!(
            md.contains(
                "| 64 | Same camera | Fine-tuned | 3 | 0.60 (36/60) [0.47, 0.71] | 0.50 - 0.70 |"
            ),
            "{md}"
        );
        // No chart against the replicate number; one against the crop size.
        let charts = charts(&variants);
        let names: Vec<&str> = charts.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["rate-build-crop-size", "training"]);
        let PanelKind::Categories { series, .. } = &charts[0].1.panels[0].kind else {
            panic!("categories")
        };
        assert_eq!(series.len(), 1, "the replicates pooled into one line");
        assert_eq!(series[0].points[0].1, 0.6, "36 of 60");
        assert!(
            pooled(&[variant(64, Some(10))]).is_empty(),
            "no replicates, no pooling"
        );
    }

    #[test]
    fn a_model_shared_by_the_replicates_counts_its_trials_once() {
        let mut variants = [
            replicate(64, 0, 10),
            replicate(64, 1, 14),
            replicate(128, 0, 18),
        ];
        for v in &mut variants {
            v.built.as_mut().unwrap().rows.push(Row {
                set_name: "same-camera".into(),
                model_name: "base".into(),
                set: "Same camera".into(),
                model: "Base".into(),
                outcome: Outcome::Trials(summary(7, 13, 20)),
                sheet: None,
            });
        }
        let p = pooled(&variants);
        let base = p.iter().find(|p| p.model == "Base").unwrap();
        assert_eq!(p.len(), 4, "two settings, two models");
        assert_eq!(base.replicates, 1);
        assert_eq!((base.task[0].0.successes, base.task[0].0.trials), (7, 20));
        let tuned = p.iter().find(|p| p.model == "Fine-tuned").unwrap();
        assert_eq!((tuned.replicates, tuned.task[0].0.trials), (2, 40));
        let charts = charts(&variants);
        let PanelKind::Categories { series, .. } = &charts[0].1.panels[0].kind else {
            panic!("categories")
        };
        let base_line = &series[charts[0].1.legend.iter().position(|l| l == "base").unwrap()];
        assert_eq!(
            base_line.points[0].2,
            Some(crate::evaluate::Rate::new(7, 20).ci95)
        );
    }

    #[test]
    fn the_page_is_self_contained() {
        let variants = [variant(64, Some(10)), variant(128, None)];
        let page = html("e", &variants, &[("p".into(), "<svg></svg>".into())]).unwrap();
        assert!(page.contains("<figure class=\"plot\" id=\"p\"><svg></svg></figure>"));
        assert!(page.contains("Not built yet: e[crop_size=128]."));
        assert!(
            !page.contains("http://") && !page.contains("https://") && !page.contains("src=\"/")
        );
    }
}
