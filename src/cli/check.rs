//! `check FILE`: reads and validates an experiment, running nothing.

use std::path::Path;

use anyhow::Result;

use super::Global;
use crate::engine::{FileHasher, Pipeline};

pub(super) fn check<P: Pipeline>(pipeline: &P, global: &Global, file: &Path) -> Result<()> {
    let files = FileHasher::open(global.cache.join("files.json"));
    let loaded = global.load(pipeline, file, &files)?;
    let variants = loaded.variants;
    println!(
        "{}: ok ({} variant{}, {} stage instances, {} distinct)",
        file.display(),
        variants,
        if variants == 1 { "" } else { "s" },
        loaded
            .dag
            .graph
            .node_weights()
            .map(|t| t.labels.len())
            .sum::<usize>(),
        loaded.dag.len()
    );
    Ok(())
}
