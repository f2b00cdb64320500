//! `status [FILE]`: the cache's size, and an experiment's stages cached by kind, with the
//! builds its recorded runs (the file's own settings and each `--set` variant) still have.

use std::path::Path;

use anyhow::Result;

use super::Global;
use crate::engine::{FileHasher, Pipeline, Store};

pub(super) fn status<P: Pipeline>(
    pipeline: &P,
    global: &Global,
    store: &Store,
    file: Option<&Path>,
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
        let dag = global.load(pipeline, file, &files)?.dag;
        let mut by_kind: std::collections::BTreeMap<&str, (usize, usize)> = Default::default();
        for t in dag.graph.node_weights() {
            let e = by_kind.entry(t.stage.kind()).or_default();
            e.1 += 1;
            if store.contains(&t.key) {
                e.0 += 1;
            }
        }
        println!("{} as {}:", file.display(), global.labels_stem(file));
        for (kind, (cached, total)) in by_kind {
            println!("  {kind:<12} {cached}/{total} cached");
        }
        let runs: Vec<_> = store
            .runs()?
            .into_iter()
            .filter(|r| r.is_of(file))
            .collect();
        if !runs.is_empty() {
            println!(
                "recorded runs (`runs` tables them; `show LABEL --set ...` shows a variant's):"
            );
        }
        for run in &runs {
            let built = run.tasks.iter().filter(|t| store.contains(&t.key)).count();
            println!(
                "  {}: {built}/{} in the cache",
                super::gc::describe(run),
                run.tasks.len()
            );
        }
    }
    Ok(())
}
