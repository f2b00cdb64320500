//! A sweep's report: every variant's task rates with their Wilson intervals under both
//! criteria, the swept values as columns, as Markdown, CSV and one self-contained HTML page
//! (plots inlined as SVG, contact sheets as data URIs: the page makes no request).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use base64::Engine as _;
use serde_json::Value as Json;

use super::plot::{Figure, Panel, PanelKind, Series};
use super::{cell, quote};
use crate::evaluate::{Criterion, Rate, Summary};

/// The swept key whose variants are replicates of one setting (the experiment's `replicate`):
/// the report pools them.
pub const REPLICATE: &str = "replicate";

/// One variant of the sweep and, when it is built, what it gave.
pub struct VariantResult {
    /// `experiment[crop_size=64]`.
    pub label: String,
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
    pub summary: Summary,
    /// The contact sheet of the trials, a PNG file.
    pub sheet: Option<std::path::PathBuf>,
}

/// The swept keys, in the sweep's order (the first variant's).
fn axes(variants: &[VariantResult]) -> Vec<&str> {
    variants
        .first()
        .map(|v| v.assignments.iter().map(|(k, _)| k.as_str()).collect())
        .unwrap_or_default()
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

/// One setting's task rate pooled over its built replicates.
pub struct Pooled {
    /// The other swept keys and their values.
    pub setting: Vec<(String, Json)>,
    pub set: String,
    pub model: String,
    pub replicates: usize,
    /// Per criterion, in [`Criterion::ALL`]'s order: the task rate over every replicate's
    /// trials, and the lowest and highest replicate's rate.
    pub task: Vec<(Rate, [f64; 2])>,
}

/// Whether two rows are one evaluation's trials (a shared artifact): equal summaries, down to
/// the spread of the chosen grasps' predicted qualities, which independent trainings do not
/// repeat.
fn same_trials(a: &Row, b: &Row) -> bool {
    a.summary == b.summary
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
            task: Criterion::ALL
                .iter()
                .map(|&c| {
                    let each: Vec<&Rate> = rows.iter().map(|r| &r.summary.rates(c).task).collect();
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

/// The pooled table's header and rows, as text cells.
fn pooled_table(pooled: &[Pooled]) -> (Vec<String>, Vec<Vec<String>>) {
    let mut header: Vec<String> = pooled
        .first()
        .map(|p| p.setting.iter().map(|(k, _)| k.clone()).collect())
        .unwrap_or_default();
    header.extend(["Set", "Model", "Replicates"].map(String::from));
    for c in Criterion::ALL {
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
            row
        })
        .collect();
    (header, rows)
}

const POOLED_NOTE: &str = "Pooled: the successes and trials of every replicate of a setting \
     (the same evaluation frames, other training frames and fine-tune seeds), with the 95% \
     Wilson interval of the pool; the range is the lowest and the highest replicate's rate. A \
     model the replicate does not change (the base: one evaluation shared by every replicate) \
     counts its trials once, as one replicate.";

pub fn markdown(experiment: &str, variants: &[VariantResult]) -> String {
    let axes = axes(variants);
    let mut out = format!(
        "## {experiment}: {} variants, {} built\n\n",
        variants.len(),
        variants.len() - missing(variants).len()
    );
    let pooled = pooled(variants);
    if !pooled.is_empty() {
        let (header, rows) = pooled_table(&pooled);
        let _ = writeln!(out, "### Pooled over replicates\n");
        let _ = writeln!(out, "| {} |", header.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
        for row in rows {
            let _ = writeln!(out, "| {} |", row.join(" | "));
        }
        let _ = writeln!(out, "\n{POOLED_NOTE}\n\n### Every variant\n");
    }
    let _ = writeln!(
        out,
        "| {} | Set | Model | Task, geometric | Task, physical | Pick, geometric | Place, geometric |",
        axes.join(" | ")
    );
    let _ = writeln!(out, "|{}", "---|".repeat(axes.len() + 6));
    for v in variants {
        let values: Vec<String> = v.assignments.iter().map(|(_, x)| value_text(x)).collect();
        match &v.built {
            None => {
                let _ = writeln!(
                    out,
                    "| {} | not built yet |{}",
                    values.join(" | "),
                    " |".repeat(5)
                );
            }
            Some(b) => {
                for r in &b.rows {
                    let (g, p) = (&r.summary.geometric, &r.summary.physical);
                    let _ = writeln!(
                        out,
                        "| {} | {} | {} | {} | {} | {} | {} |",
                        values.join(" | "),
                        r.set,
                        r.model,
                        cell(&g.task),
                        cell(&p.task),
                        cell(&g.pick),
                        cell(&g.place)
                    );
                }
            }
        }
    }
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
    let mut out = String::from("variant,");
    for a in &axes {
        out.push_str(&quote(a));
        out.push(',');
    }
    out.push_str("set,model,criterion,measure,successes,trials,rate,ci95_low,ci95_high\n");
    for v in variants {
        let Some(b) = &v.built else { continue };
        let values: Vec<String> = v
            .assignments
            .iter()
            .map(|(_, x)| quote(&value_text(x)))
            .collect();
        for r in &b.rows {
            for criterion in Criterion::ALL {
                let rates = r.summary.rates(criterion);
                for (measure, rate) in [
                    ("task", &rates.task),
                    ("pick", &rates.pick),
                    ("place", &rates.place),
                ] {
                    let _ = writeln!(
                        out,
                        "{},{},{},{},{},{measure},{},{},{:.4},{:.4},{:.4}",
                        quote(&v.label),
                        values.join(","),
                        quote(&r.set),
                        quote(&r.model),
                        criterion.name(),
                        rate.successes,
                        rate.trials,
                        rate.rate,
                        rate.ci95[0],
                        rate.ci95[1]
                    );
                }
            }
        }
    }
    out
}

/// How a swept value reads on an axis or in a legend: `off` for null and false, `on` for true
/// and for the one value of an axis that otherwise has only null (a setting switched on),
/// a number's or a string's text, a mapping's `key=value` pairs.
fn value_label(variants: &[VariantResult], axis: usize, value: &Json) -> String {
    let others: Vec<&Json> = distinct_values(variants, axis)
        .into_iter()
        .filter(|v| !v.is_null())
        .collect();
    match value {
        Json::Null | Json::Bool(false) => "off".into(),
        Json::Bool(true) => "on".into(),
        Json::Object(_) | Json::Array(_)
            if others.len() == 1 && others.len() < distinct_values(variants, axis).len() =>
        {
            "on".into()
        }
        Json::Object(m) => m
            .iter()
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .collect::<Vec<_>>()
            .join(" "),
        other => value_text(other),
    }
}

/// An axis's values in the order the variants first show them.
fn distinct_values(variants: &[VariantResult], axis: usize) -> Vec<&Json> {
    let mut values: Vec<&Json> = Vec::new();
    for v in variants {
        if let Some((_, x)) = v.assignments.get(axis)
            && !values.contains(&x)
        {
            values.push(x);
        }
    }
    values
}

/// A swept key's last part: `crop_size` for `build.crop_size`.
fn short_key(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

/// A model's task rate on one set under one setting (replicates pooled): what a figure plots.
struct Measured<'a> {
    /// The variant's swept values, the replicate left out.
    setting: Vec<(usize, &'a Json)>,
    set: &'a str,
    model: &'a str,
    /// In [`Criterion::ALL`]'s order.
    task: Vec<Rate>,
    /// The rows pooled, so that a shared evaluation counts once.
    rows: Vec<&'a Row>,
}

fn measured(variants: &[VariantResult]) -> Vec<Measured<'_>> {
    let axes = axes(variants);
    let replicate = axes.iter().position(|a| *a == REPLICATE);
    let mut out: Vec<Measured> = Vec::new();
    for v in variants {
        let Some(b) = &v.built else { continue };
        let setting: Vec<(usize, &Json)> = v
            .assignments
            .iter()
            .enumerate()
            .filter(|(i, _)| Some(*i) != replicate)
            .map(|(i, (_, x))| (i, x))
            .collect();
        for r in &b.rows {
            let task: Vec<Rate> = Criterion::ALL
                .iter()
                .map(|&c| r.summary.rates(c).task)
                .collect();
            let same = out
                .iter_mut()
                .find(|m| m.setting == setting && m.set == r.set_name && m.model == r.model_name);
            match same {
                Some(m) if m.rows.iter().any(|x| same_trials(x, r)) => {}
                // Another replicate of a setting: its trials join the pool.
                Some(m) => {
                    m.rows.push(r);
                    for (pooled, t) in m.task.iter_mut().zip(&task) {
                        *pooled =
                            Rate::new(pooled.successes + t.successes, pooled.trials + t.trials);
                    }
                }
                None => out.push(Measured {
                    setting: setting.clone(),
                    set: &r.set_name,
                    model: &r.model_name,
                    task,
                    rows: vec![r],
                }),
            }
        }
    }
    out
}

fn distinct<'a>(items: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for i in items {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

/// The figures of a sweep, as `(file stem, figure)`: per swept key (the replicate aside) the
/// task rate of every model against the key's values, a panel per evaluation set and
/// criterion, a line per model and setting of the other keys (one per model where the other
/// keys do not change it: a shared base); for a 2-D grid a heat map per model whose rates
/// vary, in the same panels; the fine-tunes' held-out curves. Replicates are pooled.
pub fn charts(variants: &[VariantResult]) -> Vec<(String, Figure)> {
    let axes = axes(variants);
    let data = measured(variants);
    let sets = distinct(data.iter().map(|m| m.set));
    let models = distinct(data.iter().map(|m| m.model));
    let label = |axis: usize, x: &Json| value_label(variants, axis, x);
    let mut figures = Vec::new();
    for (a, axis) in axes.iter().enumerate() {
        let values = distinct_values(variants, a);
        if *axis == REPLICATE || values.len() < 2 {
            continue;
        }
        let categories: Vec<String> = values.iter().map(|x| label(a, x)).collect();
        // (model, the other keys' values) -> per (set, criterion) its points.
        type Points = Vec<(f64, f64, Option<[f64; 2]>)>;
        let mut lines: Vec<(&str, String, Vec<Points>)> = Vec::new();
        let panel = |s: usize, c: usize| c * sets.len() + s;
        for m in &data {
            let Some(&(_, x)) = m.setting.iter().find(|(i, _)| *i == a) else {
                continue;
            };
            let rest: Vec<String> = m
                .setting
                .iter()
                .filter(|(i, _)| *i != a)
                .map(|&(i, x)| format!("{}={}", short_key(axes[i]), label(i, x)))
                .collect();
            let rest = rest.join(", ");
            let at = values.iter().position(|v| *v == x).unwrap_or(0) as f64;
            let s = sets.iter().position(|s| *s == m.set).unwrap_or(0);
            let line = match lines
                .iter()
                .position(|(mm, r, _)| *mm == m.model && *r == rest)
            {
                Some(i) => i,
                None => {
                    lines.push((
                        m.model,
                        rest,
                        vec![Vec::new(); sets.len() * Criterion::ALL.len()],
                    ));
                    lines.len() - 1
                }
            };
            for (c, rate) in m.task.iter().enumerate() {
                lines[line].2[panel(s, c)].push((at, rate.rate, Some(rate.ci95)));
            }
        }
        for (_, _, points) in &mut lines {
            for p in points {
                p.sort_by(|p, q| p.0.total_cmp(&q.0));
            }
        }
        // A model the other keys leave unchanged is one line.
        let mut legend: Vec<String> = Vec::new();
        let mut kept: Vec<(usize, &Vec<Points>)> = Vec::new();
        for model in &models {
            let own: Vec<&(&str, String, Vec<Points>)> =
                lines.iter().filter(|(m, _, _)| m == model).collect();
            if own.is_empty() {
                continue;
            }
            if own.iter().all(|(_, _, p)| *p == own[0].2) {
                legend.push(model.to_string());
                kept.push((legend.len() - 1, &own[0].2));
            } else {
                for (m, rest, p) in own {
                    legend.push(if rest.is_empty() {
                        m.to_string()
                    } else {
                        format!("{m}, {rest}")
                    });
                    kept.push((legend.len() - 1, p));
                }
            }
        }
        let mut panels = Vec::new();
        for (c, criterion) in Criterion::ALL.iter().enumerate() {
            for (s, set) in sets.iter().enumerate() {
                panels.push(Panel {
                    title: format!("{set}, {}", criterion.name()),
                    x_label: axis.to_string(),
                    y_label: "task success rate".into(),
                    kind: PanelKind::Categories {
                        categories: categories.clone(),
                        y_range: [0.0, 1.0],
                        series: kept
                            .iter()
                            .map(|(legend, points)| Series {
                                legend: *legend,
                                points: points[panel(s, c)].clone(),
                            })
                            .filter(|s| !s.points.is_empty())
                            .collect(),
                    },
                });
            }
        }
        figures.push((
            format!("rate-{}", slug(axis)),
            Figure {
                title: format!("Task success against {axis} (95% Wilson intervals)"),
                columns: sets.len(),
                panels,
                legend,
            },
        ));
    }
    if axes.len() == 2 && !axes.contains(&REPLICATE) {
        let (xs, ys) = (distinct_values(variants, 0), distinct_values(variants, 1));
        if xs.len() > 1 && ys.len() > 1 {
            for model in &models {
                let cell = |s: &str, c: usize, x: &Json, y: &Json| {
                    data.iter()
                        .find(|m| {
                            m.model == *model
                                && m.set == s
                                && m.setting.iter().any(|&(i, v)| i == 0 && v == x)
                                && m.setting.iter().any(|&(i, v)| i == 1 && v == y)
                        })
                        .map(|m| m.task[c].rate)
                };
                let mut panels = Vec::new();
                for (c, criterion) in Criterion::ALL.iter().enumerate() {
                    for set in &sets {
                        panels.push(Panel {
                            title: format!("{set}, {}", criterion.name()),
                            x_label: axes[0].to_string(),
                            y_label: axes[1].to_string(),
                            kind: PanelKind::HeatMap {
                                columns: xs.iter().map(|x| label(0, x)).collect(),
                                rows: ys.iter().map(|y| label(1, y)).collect(),
                                values: ys
                                    .iter()
                                    .map(|y| xs.iter().map(|x| cell(set, c, x, y)).collect())
                                    .collect(),
                            },
                        });
                    }
                }
                let varies = panels.iter().any(|p| match &p.kind {
                    PanelKind::HeatMap { values, .. } => {
                        values.iter().flatten().any(|v| *v != values[0][0])
                    }
                    _ => false,
                });
                if varies {
                    figures.push((
                        format!("grid-{}", slug(model)),
                        Figure {
                            title: format!("{model}: task success"),
                            columns: sets.len(),
                            panels,
                            legend: Vec::new(),
                        },
                    ));
                }
            }
        }
    }
    let curves: Vec<(&VariantResult, &Curve)> = variants
        .iter()
        .filter_map(|v| v.built.as_ref()?.curve.as_ref().map(|c| (v, c)))
        .collect();
    if !curves.is_empty() {
        let top = curves
            .iter()
            .flat_map(|(_, c)| c.iter().map(|p| p.1))
            .fold(0.0f64, f64::max);
        let panel = |title: &str,
                     y_label: &str,
                     y_range: [f64; 2],
                     pick: fn(&(f64, f64, f64)) -> f64| Panel {
            title: title.into(),
            x_label: "epoch".into(),
            y_label: y_label.into(),
            kind: PanelKind::Curves {
                y_range,
                series: curves
                    .iter()
                    .enumerate()
                    .map(|(i, (_, c))| Series {
                        legend: i,
                        points: c.iter().map(|p| (p.0, pick(p), None)).collect(),
                    })
                    .collect(),
            },
        };
        figures.push((
            "training".to_string(),
            Figure {
                title: "Fine-tune: held-out curves".into(),
                columns: 2,
                panels: vec![
                    panel("loss", "loss (nats)", [0.0, (top * 1.1).max(0.1)], |p| p.1),
                    panel("balanced accuracy", "balanced accuracy", [0.0, 1.0], |p| {
                        p.2
                    }),
                ],
                legend: curves
                    .iter()
                    .map(|(v, _)| short_name(variants, v))
                    .collect(),
            },
        ));
    }
    figures
}

/// A variant by its swept values: `crop_size=64, camera_jitter=on`.
fn short_name(variants: &[VariantResult], v: &VariantResult) -> String {
    if v.assignments.is_empty() {
        v.label.clone()
    } else {
        v.assignments
            .iter()
            .enumerate()
            .map(|(i, (k, x))| format!("{}={}", short_key(k), value_label(variants, i, x)))
            .collect::<Vec<_>>()
            .join(", ")
    }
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

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `index.html`: the table, the plots (their SVG inlined) and every variant's contact sheets
/// as data URIs. A small script records on the body how many images failed to decode, how
/// many plots there are, how many of their texts run outside their image and how many cover a
/// data point, for the test that opens the page in a headless browser.
pub fn html(
    experiment: &str,
    variants: &[VariantResult],
    plots: &[(String, String)],
) -> Result<String> {
    let axes = axes(variants);
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>{0}: sweep report</title><style>\
         body{{font-family:sans-serif;margin:2em;max-width:80em}}\
         table{{border-collapse:collapse;font-size:90%}}\
         td,th{{border:1px solid #bbb;padding:.25em .5em;text-align:left}}\
         .missing{{color:#a33}} figure{{display:inline-block;margin:.5em}}\
         img.sheet{{max-width:100%}}</style></head><body>\n<h1>{0}</h1>\n",
        escape(experiment)
    );
    let missing = missing(variants);
    let _ = writeln!(
        out,
        "<p>{} variants, {} built.{}</p>",
        variants.len(),
        variants.len() - missing.len(),
        if missing.is_empty() {
            String::new()
        } else {
            format!(
                " <span class=\"missing\">Not built yet: {}.</span>",
                escape(&missing.join(", "))
            )
        }
    );
    let pooled = pooled(variants);
    if !pooled.is_empty() {
        let (header, rows) = pooled_table(&pooled);
        out.push_str("<h2>Pooled over replicates</h2>\n<table><tr>");
        for h in &header {
            let _ = write!(out, "<th>{}</th>", escape(h));
        }
        out.push_str("</tr>\n");
        for row in rows {
            let cells: String = row
                .iter()
                .map(|c| format!("<td>{}</td>", escape(c)))
                .collect();
            let _ = writeln!(out, "<tr>{cells}</tr>");
        }
        let _ = writeln!(
            out,
            "</table>\n<p>{}</p>\n<h2>Every variant</h2>",
            escape(POOLED_NOTE)
        );
    }
    out.push_str("<table><tr>");
    for a in &axes {
        let _ = write!(out, "<th>{}</th>", escape(a));
    }
    out.push_str(
        "<th>Set</th><th>Model</th><th>Task, geometric</th><th>Task, physical</th>\
         <th>Pick</th><th>Place</th></tr>\n",
    );
    for v in variants {
        let values: String = v
            .assignments
            .iter()
            .map(|(_, x)| format!("<td>{}</td>", escape(&value_text(x))))
            .collect();
        match &v.built {
            None => {
                let _ = writeln!(
                    out,
                    "<tr>{values}<td colspan=\"6\" class=\"missing\">not built yet</td></tr>"
                );
            }
            Some(b) => {
                for r in &b.rows {
                    let (g, p) = (&r.summary.geometric, &r.summary.physical);
                    let _ = writeln!(
                        out,
                        "<tr>{values}<td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                        escape(&r.set),
                        escape(&r.model),
                        cell(&g.task),
                        cell(&p.task),
                        cell(&g.pick),
                        cell(&g.place)
                    );
                }
            }
        }
    }
    out.push_str("</table>\n<p>Rates with successes/trials and 95% Wilson intervals.</p>\n");
    if !plots.is_empty() {
        out.push_str("<h2>Plots</h2>\n");
        for (name, svg) in plots {
            let _ = writeln!(
                out,
                "<figure class=\"plot\" id=\"{}\">{svg}</figure>",
                escape(name)
            );
        }
    }
    out.push_str("<h2>Trials</h2>\n");
    for v in variants {
        let Some(b) = &v.built else { continue };
        for r in &b.rows {
            let Some(sheet) = &r.sheet else { continue };
            let bytes = std::fs::read(sheet)?;
            let _ = writeln!(
                out,
                "<figure><figcaption>{}: {}, {}</figcaption><img class=\"sheet\" alt=\"trials\" \
                 src=\"data:image/png;base64,{}\"></figure>",
                escape(&short_name(variants, v)),
                escape(&r.model),
                escape(&r.set),
                base64::engine::general_purpose::STANDARD.encode(&bytes)
            );
        }
    }
    out.push_str(
        "<script>window.addEventListener('load',function(){var bad=0;\
         document.querySelectorAll('img').forEach(function(i){if(!i.complete||i.naturalWidth===0)bad++;});\
         document.body.setAttribute('data-images',document.images.length);\
         document.body.setAttribute('data-broken-images',bad);\
         var plots=0,outside=[],over=[];\
         document.querySelectorAll('figure.plot svg').forEach(function(svg){plots++;\
         var f=svg.getBoundingClientRect();\
         var dots=[].map.call(svg.querySelectorAll('circle'),function(c){return c.getBoundingClientRect();});\
         svg.querySelectorAll('text').forEach(function(t){var b=t.getBoundingClientRect(),n=svg.parentNode.id+': '+t.textContent;\
         if(b.left<f.left||b.top<f.top||b.right>f.right||b.bottom>f.bottom)outside.push(n);\
         dots.forEach(function(d){if(b.left<d.right&&d.left<b.right&&b.top<d.bottom&&d.top<b.bottom)over.push(n);});});});\
         document.body.setAttribute('data-plots',plots);\
         document.body.setAttribute('data-text-outside',outside.length);\
         document.body.setAttribute('data-text-over-points',over.length);\
         document.body.setAttribute('data-layout-faults',outside.concat(over).join(' | '));});</script>\n</body></html>\n"
    );
    Ok(out)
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
    use super::*;
    use crate::report::tests::summary;

    fn variant(crop: i64, placed: Option<usize>) -> VariantResult {
        VariantResult {
            label: format!("e[crop_size={crop}]"),
            assignments: vec![("build.crop_size".into(), Json::from(crop))],
            built: placed.map(|p| Built {
                rows: vec![Row {
                    set_name: "same-camera".into(),
                    model_name: "finetuned".into(),
                    set: "Same camera".into(),
                    model: "Fine-tuned".into(),
                    summary: summary(p, 20 - p, 20),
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
        // Two built variants, two criteria, three measures.
        assert_eq!(csv.lines().count(), 1 + 2 * 2 * 3);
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
        assert_eq!(titles, ["same-camera, geometric", "same-camera, physical"]);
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
                    summary: summary(7, 0, 20),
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
                summary: summary(7, 13, 20),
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
