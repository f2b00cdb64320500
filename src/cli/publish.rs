//! Publishing: the outputs of published stages copied from the cache to `reports/<variant>/`,
//! for `run` and `report`.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};

use super::build_key::absent_inputs;
use crate::engine::{self, Dag, Store};

/// Builds each published task that is not in the store but whose inputs are, one at a time;
/// writes the partial form of one that takes missing inputs (a sweep's report, a report beside
/// a failed evaluation) and has some of them straight into the reports folder. Returns a line
/// per report still missing or partial, naming what it lacks.
pub(super) fn rebuild_reports(dag: &Dag, store: &Store, reports: &Path) -> Result<Vec<String>> {
    let mut missing = Vec::new();
    for i in dag.order() {
        let task = dag.task(i);
        if task.published.is_empty() || store.contains(&task.key) {
            continue;
        }
        let absent = absent_inputs(dag, store, i);
        if absent.is_empty() {
            if let engine::Outcome::Failed { error, .. } =
                engine::build::build_one(dag, store, i, 1, &engine::Quiet)
            {
                bail!("{}: {error}", task.label());
            }
            eprintln!("built   {}", task.label());
        } else if task.stage.partial() && absent.len() < stage_inputs(task) {
            for variant in &task.published {
                let dir = reports.join(variant);
                let staging = dir.join(".partial");
                let _ = std::fs::remove_dir_all(&staging);
                engine::build::run_partial(dag, store, i, &staging)
                    .with_context(|| format!("the partial {}", task.label()))?;
                copy_tree(&staging, &dir, &mut Published::default())?;
                std::fs::remove_dir_all(&staging)?;
            }
            missing.push(format!(
                "{} is partial, without: {}",
                task.label(),
                absent.join(", ")
            ));
        } else {
            missing.push(format!(
                "{} is not written, it needs: {}",
                task.label(),
                absent.join(", ")
            ));
        }
    }
    Ok(missing)
}

/// How many of a task's inputs are other tasks' (a partial report needs one of them built).
fn stage_inputs(task: &engine::Task) -> usize {
    task.inputs
        .iter()
        .filter(|i| matches!(i.from, engine::dag::InputFrom::Task(_)))
        .count()
}

/// What publishing last copied, by destination: the source's and the copy's size and
/// modification time. A file whose source and copy both still match is neither read nor
/// written again, so a no-op run does not read megabytes of recordings.
#[derive(Default, serde::Serialize, serde::Deserialize)]
struct Published {
    files: std::collections::BTreeMap<String, [(u64, u128); 2]>,
    #[serde(skip)]
    changed: bool,
}

impl Published {
    const FILE: &'static str = ".published.json";

    /// The record under `reports`; none (everything compared again) when it is unreadable.
    fn load(reports: &Path) -> Published {
        std::fs::read(reports.join(Self::FILE))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default()
    }

    fn save(&self, reports: &Path) -> Result<()> {
        std::fs::create_dir_all(reports)?;
        engine::store::write_atomically(&reports.join(Self::FILE), &serde_json::to_vec(self)?)
    }

    fn fingerprint(path: &Path) -> Option<(u64, u128)> {
        let meta = std::fs::metadata(path).ok()?;
        let mtime = meta
            .modified()
            .ok()?
            .duration_since(std::time::UNIX_EPOCH)
            .ok()?;
        Some((meta.len(), mtime.as_nanos()))
    }

    fn unchanged(&self, from: &Path, to: &Path) -> bool {
        let now = [Self::fingerprint(from), Self::fingerprint(to)];
        match (self.files.get(&to.to_string_lossy().into_owned()), now) {
            (Some(&[a, b]), [Some(x), Some(y)]) => a == x && b == y,
            _ => false,
        }
    }

    fn copied(&mut self, from: &Path, to: &Path) {
        if let (Some(a), Some(b)) = (Self::fingerprint(from), Self::fingerprint(to)) {
            self.files.insert(to.to_string_lossy().into_owned(), [a, b]);
            self.changed = true;
        }
    }
}

/// Copies every file under `from` to the same place under `to`, rewriting only files whose
/// bytes changed; returns the paths written.
fn copy_tree(from: &Path, to: &Path, published: &mut Published) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if from.is_dir() {
        std::fs::create_dir_all(to).with_context(|| format!("cannot create {}", to.display()))?;
        let mut entries: Vec<PathBuf> = std::fs::read_dir(from)
            .with_context(|| format!("cannot read {}", from.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<std::io::Result<_>>()?;
        entries.sort();
        for entry in entries {
            let name = entry.file_name().expect("a directory entry has a name");
            written.extend(copy_tree(&entry, &to.join(name), published)?);
        }
    } else {
        if !published.unchanged(from, to) {
            let bytes =
                std::fs::read(from).with_context(|| format!("cannot read {}", from.display()))?;
            if std::fs::read(to).ok().as_deref() != Some(bytes.as_slice()) {
                engine::store::write_atomically(to, &bytes)?;
            }
            published.copied(from, to);
        }
        written.push(to.to_path_buf());
    }
    Ok(written)
}

/// Copies the outputs (files, or folders whole) of every published task that is in the store
/// to `<reports>/<variant>/`, rewriting only files whose bytes changed; returns the paths.
pub(super) fn publish(dag: &Dag, store: &Store, reports: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut published = Published::load(reports);
    for task in dag.graph.node_weights() {
        if task.published.is_empty() || !store.contains(&task.key) {
            continue;
        }
        for variant in &task.published {
            let dir = reports.join(variant);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            for file in task.stage.outputs() {
                written.extend(copy_tree(
                    &store.out_dir(&task.key).join(&file),
                    &dir.join(&file),
                    &mut published,
                )?);
            }
        }
    }
    if published.changed {
        published.save(reports)?;
    }
    Ok(written)
}
