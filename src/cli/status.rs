//! `status [FILE]`: the cache's size, and an experiment's stages cached by kind.

use std::path::Path;

use anyhow::Result;

use crate::engine::{FileHasher, Pipeline, Store};
use crate::spec::Override;

pub(super) fn status<P: Pipeline>(
    pipeline: &P,
    store: &Store,
    file: Option<&Path>,
    sets: &[Override],
) -> Result<()> {
    let keys = store.keys()?;
    let bytes: u64 = keys.iter().map(|k| store.size_of(k)).sum();
    println!(
        "cache {}: {} artifacts, {:.1} MB",
        store.root().display(),
        keys.len(),
        bytes as f64 / 1e6
    );
    let abandoned = store.abandoned_staging()?;
    if !abandoned.is_empty() {
        println!(
            "{} staging folders of stages that failed or were interrupted, with their logs (gc removes them)",
            abandoned.len()
        );
    }
    if let Some(file) = file {
        let files = FileHasher::open(store.file_memo_path());
        let dag = crate::load::load(pipeline, file, sets, &files)?.dag;
        let mut by_kind: std::collections::BTreeMap<&str, (usize, usize)> = Default::default();
        for t in dag.graph.node_weights() {
            let e = by_kind.entry(t.stage.kind()).or_default();
            e.1 += 1;
            if store.contains(&t.key) {
                e.0 += 1;
            }
        }
        println!("{}:", file.display());
        for (kind, (cached, total)) in by_kind {
            println!("  {kind:<12} {cached}/{total} cached");
        }
    }
    Ok(())
}
