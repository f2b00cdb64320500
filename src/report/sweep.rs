//! A sweep's report: every variant's task rates with their Wilson intervals under both
//! criteria, the swept values as columns, as Markdown, CSV and one self-contained HTML page
//! (plots inlined as SVG, contact sheets as data URIs: the page makes no request).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use base64::Engine as _;
use serde_json::Value as Json;

use super::plot::{Chart, Series};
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

pub struct Built {
    /// A row per evaluation set and model, in the variant's table order.
    pub rows: Vec<Row>,
    /// The fine-tune's held-out curve: `(epoch, loss, balanced accuracy)`.
    pub curve: Option<Vec<(f64, f64, f64)>>,
}

pub struct Row {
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
     Wilson interval of the pool; the range is the lowest and the highest replicate's rate.";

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

/// The plots of a sweep: for each swept number and criterion the task rate of every set and
/// model against it; for a 2-D grid a heat map per set, model and criterion; the fine-tunes'
/// held-out curves. As `(file stem, chart)`.
pub fn charts(variants: &[VariantResult]) -> Vec<(String, Chart)> {
    let axes = axes(variants);
    let mut charts = Vec::new();
    let built: Vec<(&VariantResult, &Built)> = variants
        .iter()
        .filter_map(|v| v.built.as_ref().map(|b| (v, b)))
        .collect();
    let pairs: Vec<(String, String)> = {
        let mut pairs: Vec<(String, String)> = built
            .iter()
            .flat_map(|(_, b)| b.rows.iter().map(|r| (r.set.clone(), r.model.clone())))
            .collect();
        pairs.sort();
        pairs.dedup();
        pairs
    };
    let numeric =
        |axis: usize, v: &VariantResult| v.assignments.get(axis).and_then(|a| a.1.as_f64());
    for (a, axis) in axes.iter().enumerate() {
        if *axis == REPLICATE || !variants.iter().all(|v| numeric(a, v).is_some()) {
            continue;
        }
        for criterion in Criterion::ALL {
            let mut series = Vec::new();
            for (set, model) in &pairs {
                // The other axes' values split the line, so that a grid gives one per setting.
                let mut by_rest: Vec<(String, Series)> = Vec::new();
                for (v, b) in &built {
                    let Some(r) = b.rows.iter().find(|r| &r.set == set && &r.model == model) else {
                        continue;
                    };
                    let rest: Vec<String> = v
                        .assignments
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| *i != a)
                        .map(|(_, (k, x))| format!("{k}={}", value_text(x)))
                        .collect();
                    let name = if rest.is_empty() {
                        format!("{model}, {set}")
                    } else {
                        format!("{model}, {set}, {}", rest.join(", "))
                    };
                    let rate = &r.summary.rates(criterion).task;
                    let point = (numeric(a, v).unwrap(), rate.rate, Some(rate.ci95));
                    match by_rest.iter_mut().find(|(n, _)| *n == name) {
                        Some((_, s)) => s.points.push(point),
                        None => by_rest.push((
                            name.clone(),
                            Series {
                                name,
                                points: vec![point],
                            },
                        )),
                    }
                }
                series.extend(by_rest.into_iter().map(|(_, mut s)| {
                    s.points.sort_by(|p, q| p.0.total_cmp(&q.0));
                    s
                }));
            }
            charts.push((
                format!("rate-{}-{}", slug(axis), criterion.name()),
                Chart::Lines {
                    title: format!("Task success ({}) against {axis}", criterion.name()),
                    x_label: axis.to_string(),
                    y_label: "task success rate".into(),
                    y_range: [0.0, 1.0],
                    series,
                },
            ));
        }
    }
    if axes.len() == 2 && !axes.contains(&REPLICATE) {
        let distinct = |i: usize| {
            let mut values: Vec<String> = Vec::new();
            for v in variants {
                let t = value_text(&v.assignments[i].1);
                if !values.contains(&t) {
                    values.push(t);
                }
            }
            values
        };
        let (columns, rows) = (distinct(0), distinct(1));
        if columns.len() > 1 && rows.len() > 1 {
            for (set, model) in &pairs {
                for criterion in Criterion::ALL {
                    let values = rows
                        .iter()
                        .map(|y| {
                            columns
                                .iter()
                                .map(|x| {
                                    built.iter().find_map(|(v, b)| {
                                        (value_text(&v.assignments[0].1) == *x
                                            && value_text(&v.assignments[1].1) == *y)
                                            .then(|| {
                                                b.rows
                                                    .iter()
                                                    .find(|r| &r.set == set && &r.model == model)
                                                    .map(|r| r.summary.rates(criterion).task.rate)
                                            })
                                            .flatten()
                                    })
                                })
                                .collect()
                        })
                        .collect();
                    charts.push((
                        format!("grid-{}-{}-{}", slug(model), slug(set), criterion.name()),
                        Chart::HeatMap {
                            title: format!("{model}, {set}: task success ({})", criterion.name()),
                            x_label: axes[0].to_string(),
                            y_label: axes[1].to_string(),
                            columns: columns.clone(),
                            rows: rows.clone(),
                            values,
                        },
                    ));
                }
            }
        }
    }
    let curves: Vec<(&VariantResult, &Vec<(f64, f64, f64)>)> = built
        .iter()
        .filter_map(|(v, b)| b.curve.as_ref().map(|c| (*v, c)))
        .collect();
    if !curves.is_empty() {
        for (stem, title, pick) in [
            ("training-loss", "Fine-tune: held-out loss", 1usize),
            (
                "training-balanced-accuracy",
                "Fine-tune: held-out balanced accuracy",
                2,
            ),
        ] {
            let series: Vec<Series> = curves
                .iter()
                .map(|(v, c)| Series {
                    name: short_name(v),
                    points: c
                        .iter()
                        .map(|p| (p.0, if pick == 1 { p.1 } else { p.2 }, None))
                        .collect(),
                })
                .collect();
            let top = series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1))
                .fold(0.0f64, f64::max);
            charts.push((
                stem.to_string(),
                Chart::Lines {
                    title: title.into(),
                    x_label: "epoch".into(),
                    y_label: if pick == 1 {
                        "loss (nats)"
                    } else {
                        "balanced accuracy"
                    }
                    .into(),
                    y_range: if pick == 1 {
                        [0.0, (top * 1.1).max(0.1)]
                    } else {
                        [0.0, 1.0]
                    },
                    series,
                },
            ));
        }
    }
    charts
}

fn short_name(v: &VariantResult) -> String {
    if v.assignments.is_empty() {
        v.label.clone()
    } else {
        v.assignments
            .iter()
            .map(|(k, x)| format!("{}={}", k.rsplit('.').next().unwrap_or(k), value_text(x)))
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
/// as data URIs. A small script records on the body how many images failed to decode, for
/// the test that opens the page in a headless browser.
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
            let _ = writeln!(out, "<figure id=\"{}\">{svg}</figure>", escape(name));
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
                escape(&short_name(v)),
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
         document.body.setAttribute('data-broken-images',bad);});</script>\n</body></html>\n",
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
    fn a_numeric_sweep_plots_rate_against_it_and_the_training_curves() {
        let variants = [variant(64, Some(10)), variant(128, Some(18))];
        let charts = charts(&variants);
        let names: Vec<&str> = charts.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "rate-build-crop-size-geometric",
                "rate-build-crop-size-physical",
                "training-loss",
                "training-balanced-accuracy"
            ]
        );
        let Chart::Lines { series, .. } = &charts[0].1 else {
            panic!("a line chart")
        };
        assert_eq!(series.len(), 1);
        assert_eq!(series[0].points[1].0, 128.0);
        assert_eq!(series[0].points[1].1, 0.9);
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
        let names: Vec<String> = charts(&variants).into_iter().map(|(n, _)| n).collect();
        assert!(names.iter().all(|n| !n.contains("replicate")), "{names:?}");
        assert!(names.contains(&"rate-build-crop-size-geometric".to_string()));
        assert!(
            pooled(&[variant(64, Some(10))]).is_empty(),
            "no replicates, no pooling"
        );
    }

    #[test]
    fn the_page_is_self_contained() {
        let variants = [variant(64, Some(10)), variant(128, None)];
        let page = html("e", &variants, &[("p".into(), "<svg></svg>".into())]).unwrap();
        assert!(page.contains("<figure id=\"p\"><svg></svg></figure>"));
        assert!(page.contains("Not built yet: e[crop_size=128]."));
        assert!(
            !page.contains("http://") && !page.contains("https://") && !page.contains("src=\"/")
        );
    }
}
