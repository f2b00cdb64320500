//! The sweep's figures: a rate per variant with its interval, small multiples by set and
//! criterion.

use serde_json::Value as Json;

use super::{Curve, REPLICATE, Row, VariantResult, axes, same_trials, slug, value_text};
use crate::evaluate::{Criterion, Rate};
use crate::report::plot::{Figure, Panel, PanelKind, Series};

/// How a swept value reads on an axis or in a legend: `off` for null and false, `on` for true
/// and for the one value of an axis that otherwise has only null (a setting switched on),
/// a number's or a string's text, a mapping's `key=value` pairs.
pub(super) fn value_label(variants: &[VariantResult], axis: usize, value: &Json) -> String {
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
    /// In [`Criterion::all`]'s order.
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
            let task: Vec<Rate> = Criterion::all()
                .iter()
                .map(|&c| *r.outcome.task(c))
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
                        vec![Vec::new(); sets.len() * Criterion::all().len()],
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
        for (c, criterion) in Criterion::all().iter().enumerate() {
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
                for (c, criterion) in Criterion::all().iter().enumerate() {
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
pub(super) fn short_name(variants: &[VariantResult], v: &VariantResult) -> String {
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
