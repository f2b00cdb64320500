//! `report FILE`: the experiment's reports rebuilt from the cache, running no other stage; a
//! report some of whose evaluations are missing is written without them, and the stages whose
//! failure stops them are named with their logs.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;

use super::{Global, publish};
use crate::engine::{Dag, Pipeline, Store};

pub(super) fn report<P: Pipeline>(pipeline: &P, global: &Global, file: &Path) -> Result<ExitCode> {
    let (store, loaded) = global.open(pipeline, file, &[])?;
    let missing = publish::rebuild_reports(&loaded.dag, &store, &global.reports)?;
    for path in publish::publish(&loaded.dag, &store, &global.reports)? {
        eprintln!("report: {}", path.display());
    }
    if missing.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    let failed = failed_stages(&loaded.dag, &store);
    if failed.is_empty() {
        eprintln!(
            "still missing (`{}` builds them):",
            global.command_line("run", file)
        );
    } else {
        eprintln!("still missing:");
    }
    for line in &missing {
        eprintln!("  {line}");
    }
    if !failed.is_empty() {
        eprintln!(
            "the last run failed in these stages, which stop them (`orchestrate show LABEL` prints \
             a log's end; once mended, `{}`):",
            global.command_line("run", file)
        );
        for line in &failed {
            eprintln!("  {line}");
        }
    }
    Ok(ExitCode::from(1))
}

/// Each stage whose current key's last build failed: its label, its error's first line and
/// its log.
fn failed_stages(dag: &Dag, store: &Store) -> Vec<String> {
    dag.order()
        .into_iter()
        .map(|i| dag.task(i))
        .filter(|t| !store.contains(&t.key))
        .filter_map(|t| {
            let f = store.last_failure(t.label())?;
            (f.key == t.key).then(|| {
                let error = f.error.lines().next().unwrap_or_default();
                format!("{} FAILED: {error}\n    log: {}", f.label, f.log.display())
            })
        })
        .collect()
}
