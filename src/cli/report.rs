//! `report FILE`: the experiment's reports rebuilt from the cache, running no other stage.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;

use super::{Global, publish};
use crate::engine::Pipeline;

pub(super) fn report<P: Pipeline>(pipeline: &P, global: &Global, file: &Path) -> Result<ExitCode> {
    let (store, loaded) = global.open(pipeline, file, &[])?;
    let missing = publish::rebuild_reports(&loaded.dag, &store, &global.reports)?;
    for path in publish::publish(&loaded.dag, &store, &global.reports)? {
        eprintln!("report: {}", path.display());
    }
    if missing.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "still missing (`{}` builds them):",
        global.command_line("run", file)
    );
    for line in &missing {
        eprintln!("  {line}");
    }
    Ok(ExitCode::from(1))
}
