//! `runs [FILE]`: the recorded runs side by side, a column per run (the file's own settings
//! and each variant that `--set`s made), a row per setting and headline result, as DVC's
//! `exp show` tables its experiments.

use std::path::Path;

use anyhow::Result;

use super::Global;
use crate::engine::trace::RunTrace;
use crate::engine::{Pipeline, Store};

pub(super) fn runs<P: Pipeline>(pipeline: &P, global: &Global, file: Option<&Path>) -> Result<()> {
    let store = Store::open(&global.cache)?;
    let runs: Vec<RunTrace> = store
        .runs()?
        .into_iter()
        .filter(|r| file.is_none_or(|f| r.is_of(f)))
        .collect();
    if runs.is_empty() {
        let of = file.map_or(String::new(), |f| format!(" of {}", f.display()));
        println!(
            "no run{of} recorded in {} (`orchestrate run FILE` records one)",
            store.root().display()
        );
        return Ok(());
    }
    let columns: Vec<Column> = runs
        .iter()
        .map(|r| Column::of(pipeline, &store, r))
        .collect::<Result<_>>()?;
    print!("{}", table(&columns));
    Ok(())
}

/// A run as its column: its name and its cells by row name.
struct Column {
    name: String,
    cells: Vec<(String, String)>,
}

impl Column {
    fn of<P: Pipeline>(pipeline: &P, store: &Store, run: &RunTrace) -> Result<Column> {
        let built = run.tasks.iter().filter(|t| store.contains(&t.key)).count();
        let state = match (run.ok, built == run.tasks.len()) {
            (true, true) => "built".to_string(),
            (false, _) => format!("failed; {built} of {} built", run.tasks.len()),
            (true, false) => format!("{built} of {} still in the cache", run.tasks.len()),
        };
        let settings = if run.sets.is_empty() {
            "(the file's own)".to_string()
        } else {
            run.sets.join(" ")
        };
        let mut cells = vec![
            ("file".to_string(), run.file.clone()),
            ("settings".to_string(), settings),
            ("finished".to_string(), run.finished.clone()),
            ("state".to_string(), state),
        ];
        for task in &run.tasks {
            if !store.contains(&task.key) {
                continue;
            }
            let stage = task
                .label
                .strip_prefix(run.stem.as_str())
                .unwrap_or(&task.label);
            for (name, value) in pipeline.metrics(&task.stage, &store.out_dir(&task.key))? {
                cells.push((format!("{stage}: {name}"), value));
            }
        }
        Ok(Column {
            name: run.stem.clone(),
            cells,
        })
    }
}

/// The columns as one Markdown table, its rows in the order they first appear.
fn table(columns: &[Column]) -> String {
    let mut rows: Vec<&str> = Vec::new();
    for c in columns {
        for (name, _) in &c.cells {
            if !rows.contains(&name.as_str()) {
                rows.push(name);
            }
        }
    }
    let mut out = String::from("| |");
    for c in columns {
        out += &format!(" {} |", c.name);
    }
    out += "\n|---|";
    out += &"---|".repeat(columns.len());
    out += "\n";
    for row in rows {
        out += &format!("| {row} |");
        for c in columns {
            let cell = c
                .cells
                .iter()
                .find(|(n, _)| n == row)
                .map_or("", |(_, v)| v);
            out += &format!(" {} |", cell.replace('|', "\\|"));
        }
        out += "\n";
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_columns_and_a_row_missing_in_one_is_left_blank() {
        let cell = |n: &str, v: &str| (n.to_string(), v.to_string());
        let columns = [
            Column {
                name: "peg".into(),
                cells: vec![cell("settings", "(the file's own)"), cell("a", "0.90")],
            },
            Column {
                name: "peg+x=1".into(),
                cells: vec![cell("settings", "x=1"), cell("b", "0.5 | 1")],
            },
        ];
        assert_eq!(
            table(&columns),
            "| | peg | peg+x=1 |\n|---|---|---|\n| settings | (the file's own) | x=1 |\n\
             | a | 0.90 |  |\n| b |  | 0.5 \\| 1 |\n"
        );
    }
}
