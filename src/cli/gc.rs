//! `gc [FILE...]`: deletes every artifact that neither the given experiments nor a recorded run
//! reaches, and the staging folders that failed or interrupted stages left.

use std::collections::HashSet;
use std::path::PathBuf;

use anyhow::{Result, bail};

use super::Global;
use crate::engine::trace::RunTrace;
use crate::engine::{FileHasher, Key, Pipeline, Store};

/// Why artifacts are kept: an experiment given, or a recorded run, and how many of the
/// artifacts kept it adds to those before it.
struct Root {
    what: String,
    added: usize,
}

pub(super) fn gc<P: Pipeline>(
    pipeline: &P,
    global: &Global,
    store: &Store,
    experiments: &[PathBuf],
    forget_runs: bool,
    dry_run: bool,
) -> Result<()> {
    let stored: HashSet<Key> = store.keys()?.into_iter().collect();
    let mut live = HashSet::new();
    let mut roots = Vec::new();
    let mut keep = |what: String, keys: &mut dyn Iterator<Item = Key>| {
        let added = keys
            .filter(|k| stored.contains(k) && live.insert(*k))
            .count();
        roots.push(Root { what, added });
    };
    let files = FileHasher::open(store.file_memo_path());
    let mut given = HashSet::new();
    for file in experiments {
        let dag = global.load(pipeline, file, &files)?.dag;
        given.insert(RunTrace::id_of(
            &file.display().to_string(),
            &global.labels_stem(file),
        ));
        keep(
            format!("{} reaches", file.display()),
            &mut dag.graph.node_weights().map(|t| t.key),
        );
    }
    let mut forgotten = Vec::new();
    for run in store.runs()? {
        if forget_runs && !given.contains(&run.id()) {
            forgotten.push(run);
            continue;
        }
        keep(
            format!("the recorded run {}", describe(&run)),
            &mut run.tasks.iter().map(|t| t.key),
        );
    }
    if roots.is_empty() {
        bail!(
            "no experiment given and no run recorded in {}: refusing to treat every artifact as \
             garbage (give the experiment files whose artifacts to keep)",
            store.root().display()
        );
    }
    let mut removed = 0;
    let mut freed = 0u64;
    let mut sorted: Vec<&Key> = stored.iter().collect();
    sorted.sort();
    for key in sorted {
        if live.contains(key) {
            continue;
        }
        let size = store.size_of(key);
        let what = store
            .manifest(key)
            .map(|m| m.labels.join(", "))
            .unwrap_or_else(|_| "(unreadable manifest)".into());
        if dry_run {
            println!("would delete {}  {what}", key.short());
        } else if !store.remove(key)? {
            println!("kept {} (being built by another run)", key.short());
            continue;
        } else {
            println!("deleted {}  {what}", key.short());
        }
        removed += 1;
        freed += size;
    }
    for run in &forgotten {
        if dry_run {
            println!("would forget the run {}", describe(run));
        } else {
            store.forget_run(run)?;
            println!("forgot the run {}", describe(run));
        }
    }
    let verb = if dry_run { "would keep" } else { "kept" };
    println!("{verb} {} artifacts:", live.len());
    for root in &roots {
        println!("  {:>5}  {}", root.added, root.what);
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

/// `peg+render.frames=2 (experiments/peg.yaml --set render.frames=2, finished ...)`.
pub(super) fn describe(run: &RunTrace) -> String {
    let sets: String = run.sets.iter().map(|s| format!(" --set {s}")).collect();
    format!(
        "{} ({}{sets}, finished {})",
        run.stem, run.file, run.finished
    )
}
