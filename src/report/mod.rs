//! The comparison tables in the paper's form (Model, Success Rate Task, Pick, Place), one per
//! evaluation set, as Markdown for people and CSV for plots.

use std::fmt::Write as _;

use crate::evaluate::{Rate, Summary};

/// One evaluation set's table: a row per model.
pub struct Table<'a> {
    pub title: &'a str,
    pub rows: Vec<(&'a str, &'a Summary)>,
}

fn cell(r: &Rate) -> String {
    format!(
        "{:.2} ({}/{}) [{:.2}, {:.2}]",
        r.rate, r.successes, r.trials, r.ci95[0], r.ci95[1]
    )
}

pub fn markdown(tables: &[Table]) -> String {
    let mut out = String::new();
    for t in tables {
        let _ = writeln!(out, "### {}\n", t.title);
        out.push_str(
            "| Model | Success Rate (Task) | Success Rate (Pick) | Success Rate (Place) |\n\
             |---|---|---|---|\n",
        );
        for (model, s) in &t.rows {
            let _ = writeln!(
                out,
                "| {model} | {} | {} | {} |",
                cell(&s.task),
                cell(&s.pick),
                cell(&s.place)
            );
        }
        out.push('\n');
    }
    out.push_str(
        "Rates with successes/trials and 95% Wilson intervals. Place counts among the frames \
         whose pick succeeded; Task is pick and place.\n",
    );
    out
}

pub fn csv(tables: &[Table]) -> String {
    let mut out = String::from("set,model,measure,successes,trials,rate,ci95_low,ci95_high\n");
    for t in tables {
        for (model, s) in &t.rows {
            for (measure, r) in [("task", &s.task), ("pick", &s.pick), ("place", &s.place)] {
                let _ = writeln!(
                    out,
                    "{},{},{measure},{},{},{:.4},{:.4},{:.4}",
                    quote(t.title),
                    quote(model),
                    r.successes,
                    r.trials,
                    r.rate,
                    r.ci95[0],
                    r.ci95[1]
                );
            }
        }
    }
    out
}

/// A CSV field, quoted when it needs to be.
fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::{Trial, summarise};

    fn summary(picked: usize, placed: usize, n: usize) -> Summary {
        let trials: Vec<Trial> = (0..n)
            .map(|i| Trial {
                frame: i as u64,
                grasp: None,
                quality: None,
                t_world_tcp: None,
                width: None,
                pick: i < picked,
                place: i < placed,
                failed: None,
                reason: None,
            })
            .collect();
        summarise(&trials)
    }

    #[test]
    fn tables_have_the_papers_columns_and_one_row_per_model() {
        let (a, b) = (summary(20, 13, 20), summary(20, 18, 20));
        let tables = [Table {
            title: "Same camera",
            rows: vec![("base", &a), ("fine-tuned, peg", &b)],
        }];
        let md = markdown(&tables);
        assert!(md.contains(
            "| Model | Success Rate (Task) | Success Rate (Pick) | Success Rate (Place) |"
        ));
        assert!(
            md.contains("| base | 0.65 (13/20) [0.43, 0.82] | 1.00 (20/20)"),
            "{md}"
        );
        let csv = csv(&tables);
        assert_eq!(csv.lines().count(), 1 + 2 * 3);
        assert!(
            csv.contains("Same camera,\"fine-tuned, peg\",task,18,20,0.9000"),
            "{csv}"
        );
    }
}
