//! `gc FILE...`: deletes every artifact that none of the experiments reaches, and the staging
//! folders that failed or interrupted stages left.

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::engine::{FileHasher, Pipeline, Store};
use crate::spec::Override;

pub(super) fn gc<P: Pipeline>(
    pipeline: &P,
    store: &Store,
    experiments: &[PathBuf],
    sets: &[Override],
    dry_run: bool,
) -> Result<()> {
    let files = FileHasher::open(store.file_memo_path());
    let mut live = std::collections::HashSet::new();
    for file in experiments {
        let dag = crate::load::load(pipeline, file, sets, &files)?.dag;
        live.extend(dag.graph.node_weights().map(|t| t.key));
    }
    if live.is_empty() {
        bail!("the given experiments have no stages; refusing to treat every artifact as garbage");
    }
    let mut removed = 0;
    let mut freed = 0u64;
    for key in store.keys()? {
        if live.contains(&key) {
            continue;
        }
        let size = store.size_of(&key);
        let what = store
            .manifest(&key)
            .map(|m| m.labels.join(", "))
            .unwrap_or_else(|_| "(unreadable manifest)".into());
        if dry_run {
            println!("would delete {}  {what}", key.short());
        } else if !store.remove(&key)? {
            println!("kept {} (being built by another run)", key.short());
            continue;
        } else {
            println!("deleted {}  {what}", key.short());
        }
        removed += 1;
        freed += size;
    }
    let abandoned = if dry_run {
        store.abandoned_staging()?
    } else {
        store.remove_abandoned_staging()?
    };
    let verb = if dry_run { "would free" } else { "freed" };
    println!(
        "{removed} artifacts and {} staging folders: {verb} {:.1} MB",
        abandoned.len(),
        freed as f64 / 1e6
    );
    Ok(())
}
