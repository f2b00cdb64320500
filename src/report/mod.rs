//! The comparison tables in the paper's form (Model, Success Rate Task, Pick, Place), one per
//! evaluation set, as Markdown for people and CSV for plots.

pub mod figure;
pub mod grid;
pub mod plot;
pub mod sweep;

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::evaluate::{Criterion, Rate, Summary};

/// Rates a paper reports for a model on a set, printed beside ours.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    pub task: f64,
    pub pick: f64,
    pub place: f64,
}

/// One row: a model's summary on the set, the paper's rates when it gave some, and the
/// contact sheet of its trials (a path relative to the tables).
pub struct Row<'a> {
    pub model: &'a str,
    pub summary: &'a Summary,
    pub paper: Option<&'a Reference>,
    pub sheet: Option<String>,
}

/// One evaluation set's table: a row per model.
pub struct Table<'a> {
    pub title: &'a str,
    pub rows: Vec<Row<'a>>,
}

/// A rate as the tables print it: `0.90 (18/20) [0.70, 0.97]`.
pub(crate) fn cell(r: &Rate) -> String {
    format!(
        "{:.2} ({}/{}) [{:.2}, {:.2}]",
        r.rate, r.successes, r.trials, r.ci95[0], r.ci95[1]
    )
}

/// The paper's tables (Task, Pick, Place under its geometric criterion) with every other
/// criterion's task rate and the paper's numbers beside; then per set why the trials failed,
/// and the contact sheets.
pub fn markdown(tables: &[Table]) -> String {
    let mut out = String::new();
    for t in tables {
        let _ = writeln!(
            out,
            "### {}
",
            t.title
        );
        let others = &Criterion::all()[1..];
        let _ = writeln!(
            out,
            "| Model | Success Rate (Task) | Success Rate (Pick) | Success Rate (Place) | {}\
             Paper: Task / Pick / Place |\n|---|---|---|---|{}---|",
            others
                .iter()
                .map(|c| format!("Task, {} | ", c.name()))
                .collect::<String>(),
            "---|".repeat(others.len())
        );
        for row in &t.rows {
            let g = row.summary.rates(Criterion::GEOMETRIC);
            let paper = row.paper.map_or_else(
                || "-".to_string(),
                |p| format!("{:.2} / {:.2} / {:.2}", p.task, p.pick, p.place),
            );
            let tasks: String = others
                .iter()
                .map(|&c| format!("{} | ", cell(&row.summary.rates(c).task)))
                .collect();
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {tasks}{paper} |",
                row.model,
                cell(&g.task),
                cell(&g.pick),
                cell(&g.place),
            );
        }
        out.push_str("\nWhy the trials failed (trials per step and cause):\n\n");
        out.push_str("| Model | Criterion | Failures |\n|---|---|---|\n");
        for row in &t.rows {
            for criterion in Criterion::all() {
                let _ = writeln!(
                    out,
                    "| {} | {} | {} |",
                    row.model,
                    criterion.name(),
                    causes(row.summary, criterion)
                );
            }
        }
        out.push_str(
            "\nWhere the criteria after the paper's disagree (trials one places and the other \
             does not, by what failed):\n\n| Model | Disagreements |\n|---|---|\n",
        );
        for row in &t.rows {
            let mut d: Vec<(&String, &usize)> = row.summary.disagreements.iter().collect();
            d.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
            let cell = if d.is_empty() {
                "none".to_string()
            } else {
                let parts: Vec<String> = d.iter().map(|(k, n)| format!("{k} {n}")).collect();
                parts.join("; ")
            };
            let _ = writeln!(out, "| {} | {cell} |", row.model);
        }
        out.push_str(
            "\nThe quality the network gave the grasps it chose (mean, min - max):\n\n\
             | Model | Quality |\n|---|---|\n",
        );
        for row in &t.rows {
            let quality = row.summary.quality.map_or_else(
                || "no plan".to_string(),
                |q| format!("{:.3} ({:.3} - {:.3})", q.mean, q.min, q.max),
            );
            let _ = writeln!(out, "| {} | {quality} |", row.model);
        }
        let sheets: Vec<String> = t
            .rows
            .iter()
            .filter_map(|r| r.sheet.as_ref().map(|s| format!("![{}]({s})", r.model)))
            .collect();
        if !sheets.is_empty() {
            let _ = writeln!(out, "\n{}", sheets.join("\n"));
        }
        out.push('\n');
    }
    out.push_str(
        "Rates with successes/trials and 95% Wilson intervals. The first three columns are the \
         paper's criterion (geometric: collisions and reachability, the part attached where \
         the pads stop); Task, physical also asks that the closed hand holds the part (both \
         pads on it, force closure); Task, dynamic simulates, where the robot can move, the \
         pick, five tugs, the carry and the insertion with contacts and friction, the part \
         to come to rest at its place. Place counts among the frames whose pick succeeded; \
         Task is pick and place. In the contact sheets the jaw is green where every criterion \
         passes, amber where some do, red where none.\n",
    );
    out
}

/// The style of the reports' HTML pages (an experiment's and a sweep's).
pub(crate) const PAGE_STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:80em}\
    table{border-collapse:collapse;font-size:90%}\
    td,th{border:1px solid #bbb;padding:.25em .5em;text-align:left}\
    .missing{color:#a33} figure{display:inline-block;margin:.5em}\
    img.sheet{max-width:100%}";

/// `index.html`: an experiment's tables as one page a browser opens offline, made from their
/// Markdown (so the two say the same), the contact sheets beside it.
pub fn html_page(title: &str, markdown: &str) -> String {
    use pulldown_cmark::{Options, Parser, html};
    let page = format!("# {title}\n\n{markdown}");
    let mut body = String::new();
    html::push_html(&mut body, Parser::new_ext(&page, Options::ENABLE_TABLES));
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>orchestrate: \
         the evaluation</title><style>{PAGE_STYLE} img{{max-width:100%}}</style></head><body>\n\
         {body}</body></html>\n"
    )
}

/// A criterion's failures, most frequent cause first: `place: left finger - block 3, ...`.
fn causes(summary: &Summary, criterion: Criterion) -> String {
    let mut causes: Vec<(&String, &usize)> = summary.rates(criterion).causes.iter().collect();
    if causes.is_empty() {
        return "none".to_string();
    }
    causes.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    let parts: Vec<String> = causes.iter().map(|(c, n)| format!("{c} {n}")).collect();
    parts.join(", ")
}

pub fn csv(tables: &[Table]) -> String {
    csv_text(|w| {
        w.write_record(["set", "model"].into_iter().chain(RATE_COLUMNS))?;
        for t in tables {
            for row in &t.rows {
                for fields in rate_fields(row.summary) {
                    w.write_record(
                        [t.title, row.model]
                            .iter()
                            .copied()
                            .chain(field_strs(&fields)),
                    )?;
                }
                if let Some(p) = row.paper {
                    for (measure, rate) in [("task", p.task), ("pick", p.pick), ("place", p.place)]
                    {
                        let rate = format!("{rate:.4}");
                        w.write_record([
                            t.title, row.model, "paper", measure, "", "", &rate, "", "",
                        ])?;
                    }
                }
            }
        }
        Ok(())
    })
}

/// The columns of [`rate_fields`], after the columns that say whose rates they are.
pub(crate) const RATE_COLUMNS: [&str; 7] = [
    "criterion",
    "measure",
    "successes",
    "trials",
    "rate",
    "ci95_low",
    "ci95_high",
];

/// A summary's rates as CSV fields, one record per criterion and measure (task, pick, place).
pub(crate) fn rate_fields(summary: &Summary) -> Vec<[String; 7]> {
    let mut records = Vec::new();
    for criterion in Criterion::all() {
        let r = summary.rates(criterion);
        for (measure, rate) in [("task", &r.task), ("pick", &r.pick), ("place", &r.place)] {
            records.push(rate_record(criterion, measure, rate));
        }
    }
    records
}

/// One rate's CSV fields under [`RATE_COLUMNS`].
pub(crate) fn rate_record(criterion: Criterion, measure: &str, rate: &Rate) -> [String; 7] {
    [
        criterion.name().to_string(),
        measure.to_string(),
        rate.successes.to_string(),
        rate.trials.to_string(),
        format!("{:.4}", rate.rate),
        format!("{:.4}", rate.ci95[0]),
        format!("{:.4}", rate.ci95[1]),
    ]
}

pub(crate) fn field_strs(fields: &[String]) -> impl Iterator<Item = &str> {
    fields.iter().map(String::as_str)
}

/// The CSV text that `write` writes: the csv crate quotes a field only where it must.
pub(crate) fn csv_text(write: impl FnOnce(&mut csv::Writer<Vec<u8>>) -> csv::Result<()>) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    write(&mut w).expect("CSV records of equal length, written to memory");
    String::from_utf8(w.into_inner().expect("written to memory")).expect("fields are UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::{Step, Trial, Verdict, summarise};
    use crate::robot::pick_place::PickPlaceStep;

    /// `n` trials: the first `placed` pass both criteria; of the rest, the first `held_only`
    /// fail at the place under both, the others fail the hold (physical) and pass geometric.
    pub(crate) fn summary(placed: usize, held_only: usize, n: usize) -> Summary {
        let ok = Verdict {
            pick: true,
            place: true,
            failed: None,
            cause: None,
            reason: None,
        };
        let at_place = Verdict {
            place: false,
            failed: Some(Step::Robot(PickPlaceStep::Place)),
            cause: Some("left finger - block".to_string()),
            ..ok.clone()
        };
        let not_held = Verdict {
            pick: false,
            place: false,
            failed: Some(Step::CLOSE),
            cause: Some("no force closure".to_string()),
            reason: None,
        };
        let trials: Vec<Trial> = (0..n)
            .map(|i| {
                let (geometric, physical) = if i < placed {
                    (ok.clone(), ok.clone())
                } else if i < placed + held_only {
                    (at_place.clone(), at_place.clone())
                } else {
                    (ok.clone(), not_held.clone())
                };
                Trial {
                    frame: i as u64,
                    grasp: None,
                    quality: Some(0.25 + 0.5 * i as f32 / n as f32),
                    t_world_tcp: None,
                    width: None,
                    // The dynamic criterion as the physical one here.
                    verdicts: crate::evaluate::Verdicts::from([
                        (Criterion::GEOMETRIC, geometric),
                        (Criterion::DYNAMIC, physical.clone()),
                        (Criterion::PHYSICAL, physical),
                    ]),
                }
            })
            .collect();
        summarise(&trials)
    }

    #[test]
    fn tables_have_the_papers_columns_both_criteria_and_the_papers_numbers() {
        let (a, b) = (summary(10, 7, 20), summary(18, 2, 20));
        let paper = Reference {
            task: 0.65,
            pick: 1.0,
            place: 0.65,
        };
        let tables = [Table {
            title: "Same camera",
            rows: vec![
                Row {
                    model: "base",
                    summary: &a,
                    paper: Some(&paper),
                    sheet: Some("sheets/base.same.png".to_string()),
                },
                Row {
                    model: "fine-tuned, peg",
                    summary: &b,
                    paper: None,
                    sheet: None,
                },
            ],
        }];
        let md = markdown(&tables);
        assert!(md.contains(
            "| Model | Success Rate (Task) | Success Rate (Pick) | Success Rate (Place) | \
             Task, physical | Task, dynamic | Paper: Task / Pick / Place |\n|---|---|---|---|---|---|---|"
        ), "{md}");
        // Geometric: 13 placed (10 + 3 not held), 20 picked; physical and dynamic: 10 placed.
        assert!(
            md.contains(
                "| base | 0.65 (13/20) [0.43, 0.82] | 1.00 (20/20) [0.84, 1.00] | 0.65 (13/20) \
                 [0.43, 0.82] | 0.50 (10/20) [0.30, 0.70] | 0.50 (10/20) [0.30, 0.70] | \
                 0.65 / 1.00 / 0.65 |"
            ),
            "{md}"
        );
        assert!(
            md.contains(
                "| base | physical | place: left finger - block 7, close: no force closure 3 |"
            ),
            "{md}"
        );
        assert!(
            md.contains("| fine-tuned, peg | geometric | place: left finger - block 2 |"),
            "{md}"
        );
        assert!(md.contains("![base](sheets/base.same.png)"), "{md}");
        // Qualities 0.25 + i / 40 for i in 0..20: mean 0.4875, from 0.25 to 0.725.
        assert!(md.contains("| base | 0.487 (0.250 - 0.725) |"), "{md}");
        let csv = csv(&tables);
        assert_eq!(csv.lines().count(), 1 + 2 * 3 * 3 + 3);
        assert!(
            csv.contains("Same camera,\"fine-tuned, peg\",geometric,task,18,20,0.9000"),
            "{csv}"
        );
        assert!(
            csv.contains("Same camera,base,paper,task,,,0.6500,,"),
            "{csv}"
        );
    }
}
