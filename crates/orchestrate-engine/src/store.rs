//! The store: finished artifacts by key, under one cache folder.
//!
//! ```text
//! cache/
//!   objects/ab/<key>/     one finished artifact: manifest.json, log.txt, out/
//!   staging/<key>/        an artifact being built; renamed into objects/ when complete
//!   locks/<key>.lock      flock(2) held while a key is being built
//!   traces/<label>.json   the last key built for each stage instance (for `plan`'s reasons)
//!   traces/<label>.failed.json  its last failed build, until one succeeds (for `show`)
//!   runs/<file+variation>.json  the last run of an experiment file and variation (`gc`, `runs`)
//!   files.json            the file-hash memo
//! ```
//! The rename from `staging/` is atomic, so an artifact is either complete or absent; a run
//! killed mid-stage leaves only a staging folder, removed by whoever next takes that key's lock.
//! Locks are flock(2) locks, which the kernel releases when their holder dies: there is nothing
//! to unlock by hand after a crash.

use std::fs::{self, File};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::key::Key;
use super::trace::{FailureTrace, LabelTrace, Manifest, RunTrace};
use serde_json::Value as Json;

pub const MANIFEST: &str = "manifest.json";
pub const LOG: &str = "log.txt";
pub const OUT: &str = "out";
const RUNS: &str = "runs";

pub struct Store {
    root: PathBuf,
}

/// An exclusive claim on building one key, across threads and processes.
pub struct KeyLock {
    _file: File,
}

/// An artifact under construction.
pub struct Staging {
    pub key: Key,
    pub dir: PathBuf,
}

impl Staging {
    pub fn out_dir(&self) -> PathBuf {
        self.dir.join(OUT)
    }
    pub fn log_path(&self) -> PathBuf {
        self.dir.join(LOG)
    }
}

impl Store {
    /// The store in `root`, which it keeps as an absolute path: a stage's worker process runs
    /// in it and is handed paths relative to it.
    pub fn open(root: impl Into<PathBuf>) -> Result<Store> {
        let root: PathBuf = root.into();
        let root = std::path::absolute(&root)
            .with_context(|| format!("cannot tell where the cache folder {} is", root.display()))?;
        for sub in ["objects", "staging", "locks", "traces", RUNS] {
            fs::create_dir_all(root.join(sub)).with_context(|| {
                format!(
                    "cannot create the cache folder {}",
                    root.join(sub).display()
                )
            })?;
        }
        Ok(Store { root })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn artifact_dir(&self, key: &Key) -> PathBuf {
        let hex = key.hex();
        self.root.join("objects").join(&hex[..2]).join(hex)
    }

    pub fn out_dir(&self, key: &Key) -> PathBuf {
        self.artifact_dir(key).join(OUT)
    }

    pub fn file_memo_path(&self) -> PathBuf {
        self.root.join("files.json")
    }

    /// Whether a finished artifact exists. One `stat`: this is the whole cost of a cache hit.
    pub fn contains(&self, key: &Key) -> bool {
        self.artifact_dir(key).join(MANIFEST).is_file()
    }

    fn lock_path(&self, key: &Key) -> PathBuf {
        let hex = key.hex();
        self.root
            .join("locks")
            .join(&hex[..2])
            .join(format!("{hex}.lock"))
    }

    fn open_lock(&self, key: &Key) -> Result<File> {
        let path = self.lock_path(key);
        if let Some(dir) = path.parent() {
            fs::create_dir_all(dir)?;
        }
        // Lock files are never deleted: unlinking one while another process waits on it would
        // let two processes hold "the" lock on different inodes.
        File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("cannot open the lock {}", path.display()))
    }

    /// Waits until this process may build `key`.
    pub fn lock(&self, key: &Key) -> Result<KeyLock> {
        let file = self.open_lock(key)?;
        file.lock()
            .with_context(|| format!("cannot lock {}", self.lock_path(key).display()))?;
        Ok(KeyLock { _file: file })
    }

    /// Claims `key` if nobody else is building it.
    pub fn try_lock(&self, key: &Key) -> Result<Option<KeyLock>> {
        let file = self.open_lock(key)?;
        match file.try_lock() {
            Ok(()) => Ok(Some(KeyLock { _file: file })),
            Err(fs::TryLockError::WouldBlock) => Ok(None),
            Err(fs::TryLockError::Error(e)) => Err(e.into()),
        }
    }

    /// A fresh staging folder for `key`. Holding the key's lock proves that a staging folder
    /// already there belongs to a dead run, so it is removed first.
    pub fn begin(&self, key: &Key, _lock: &KeyLock) -> Result<Staging> {
        let dir = self.root.join("staging").join(key.hex());
        if dir.exists() {
            fs::remove_dir_all(&dir)
                .with_context(|| format!("cannot remove the leftover {}", dir.display()))?;
        }
        fs::create_dir(&dir)
            .and_then(|()| fs::create_dir(dir.join(OUT)))
            .with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Staging { key: *key, dir })
    }

    /// Writes the manifest last and renames the folder into place: the artifact appears whole.
    ///
    /// Whole against the death of a process, which is what interrupted runs are. Nothing is
    /// fsync'ed: surviving a power cut would mean syncing every output file, and a lost
    /// artifact after an OS crash costs only its rebuild if the manifest is lost with it.
    pub fn commit(&self, staging: Staging, manifest: &Manifest, _lock: &KeyLock) -> Result<()> {
        fs::write(
            staging.dir.join(MANIFEST),
            serde_json::to_vec_pretty(manifest)?,
        )?;
        let target = self.artifact_dir(&staging.key);
        if let Some(parent) = target.parent() {
            if !parent.is_dir() {
                fs::create_dir_all(parent)?;
            }
        }
        if target.exists() {
            // A manifest-less leftover (damaged by hand): the new artifact replaces it.
            fs::remove_dir_all(&target)?;
        }
        fs::rename(&staging.dir, &target).with_context(|| {
            format!(
                "cannot move {} to {}",
                staging.dir.display(),
                target.display()
            )
        })?;
        for label in &manifest.labels {
            let trace = LabelTrace {
                label: label.clone(),
                key: staging.key,
                seconds: Some(manifest.seconds),
            };
            write_atomically(&self.trace_path(label), &serde_json::to_vec(&trace)?)?;
            match fs::remove_file(self.failure_path(label)) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e)?,
                _ => {}
            }
        }
        Ok(())
    }

    /// Keeps what a failed build of `key` said, for each of its labels, until one builds.
    pub fn record_failure(
        &self,
        labels: &[String],
        key: &Key,
        error: &str,
        log: &Path,
    ) -> Result<()> {
        for label in labels {
            let trace = FailureTrace {
                label: label.clone(),
                key: *key,
                error: error.to_string(),
                log: log.to_path_buf(),
            };
            write_atomically(&self.failure_path(label), &serde_json::to_vec(&trace)?)?;
        }
        Ok(())
    }

    /// The last failed build of a stage instance label since its last successful one.
    pub fn last_failure(&self, label: &str) -> Option<FailureTrace> {
        let bytes = fs::read(self.failure_path(label)).ok()?;
        let trace: FailureTrace = serde_json::from_slice(&bytes).ok()?;
        (trace.label == label).then_some(trace)
    }

    fn failure_path(&self, label: &str) -> PathBuf {
        self.trace_path(label).with_extension("failed.json")
    }

    pub fn manifest(&self, key: &Key) -> Result<Manifest> {
        let path = self.artifact_dir(key).join(MANIFEST);
        let bytes = fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_slice(&bytes).with_context(|| {
            format!(
                "corrupt cache entry {}: its manifest is not valid (expected the JSON the engine \
                 writes); delete {} to rebuild it",
                path.display(),
                self.artifact_dir(key).display()
            )
        })
    }

    /// Adds what an executor recorded of a build to its artifact's manifest, under the key's
    /// lock and atomically: readers see the manifest before or after, never half of it.
    pub fn record_executor(&self, key: &Key, record: Json) -> Result<()> {
        let _lock = self.lock(key)?;
        let mut manifest = self.manifest(key)?;
        manifest.executor = Some(record);
        write_atomically(
            &self.artifact_dir(key).join(MANIFEST),
            &serde_json::to_vec_pretty(&manifest)?,
        )
    }

    fn trace_path(&self, label: &str) -> PathBuf {
        let name = blake3::hash(label.as_bytes()).to_hex();
        self.root
            .join("traces")
            .join(format!("{}.json", &name[..32]))
    }

    /// Keeps a run's record, replacing the last of the same experiment file and variation.
    pub fn record_run(&self, run: &RunTrace) -> Result<()> {
        write_atomically(
            &self.run_path(&run.file, &run.stem),
            &serde_json::to_vec_pretty(run)?,
        )
    }

    /// Where the run of an experiment file (wherever it was named from) under a labels stem is
    /// kept.
    fn run_path(&self, file: &str, stem: &str) -> PathBuf {
        let (file, stem) = RunTrace::id_of(file, stem);
        let id = blake3::hash(format!("{}\n{stem}", file.display()).as_bytes()).to_hex();
        self.root.join(RUNS).join(format!("{}.json", &id[..32]))
    }

    /// The last recorded run of an experiment file under a labels stem, if it is readable.
    pub fn run_of(&self, file: &str, stem: &str) -> Option<RunTrace> {
        let bytes = fs::read(self.run_path(file, stem)).ok()?;
        serde_json::from_slice(&bytes).ok()
    }

    /// Every recorded run, the earliest finished first.
    pub fn runs(&self) -> Result<Vec<RunTrace>> {
        let dir = self.root.join(RUNS);
        let mut runs = Vec::new();
        for entry in fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))? {
            let path = entry?.path();
            if path.extension().is_none_or(|e| e != "json") {
                continue;
            }
            let bytes =
                fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            let run: RunTrace = serde_json::from_slice(&bytes).with_context(|| {
                format!(
                    "corrupt run record {}: expected the JSON `run` writes; delete it to forget \
                     that run",
                    path.display()
                )
            })?;
            runs.push(run);
        }
        runs.sort_by(|a, b| (&a.finished, &a.stem).cmp(&(&b.finished, &b.stem)));
        Ok(runs)
    }

    /// Forgets a recorded run.
    pub fn forget_run(&self, run: &RunTrace) -> Result<()> {
        match fs::remove_file(self.run_path(&run.file, &run.stem)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e.into()),
            _ => Ok(()),
        }
    }

    /// Points each label's trace at `key`, an artifact a run found already built (under other
    /// labels, or before settings were changed back): `show`, `plan`'s reasons and the
    /// estimates then speak of the artifact the label stands for now. Writes only the traces
    /// that point elsewhere, so a no-op rerun reads and writes nothing more than it did.
    pub fn note_cached(&self, labels: &[String], key: &Key) -> Result<()> {
        for label in labels {
            if self.last_key(label) == Some(*key) {
                continue;
            }
            let trace = LabelTrace {
                label: label.clone(),
                key: *key,
                seconds: self.manifest(key).ok().map(|m| m.seconds),
            };
            write_atomically(&self.trace_path(label), &serde_json::to_vec(&trace)?)?;
        }
        Ok(())
    }

    /// The key a stage instance label last stood for (built, or found built), if any.
    pub fn last_key(&self, label: &str) -> Option<Key> {
        self.trace(label).map(|t| t.key)
    }

    /// How long the last build of a stage instance label took, if it was recorded.
    pub fn last_seconds(&self, label: &str) -> Option<f64> {
        self.trace(label).and_then(|t| t.seconds)
    }

    fn trace(&self, label: &str) -> Option<LabelTrace> {
        let bytes = fs::read(self.trace_path(label)).ok()?;
        let trace: LabelTrace = serde_json::from_slice(&bytes).ok()?;
        (trace.label == label).then_some(trace)
    }

    /// Every finished artifact's key.
    pub fn keys(&self) -> Result<Vec<Key>> {
        let mut keys = Vec::new();
        let objects = self.root.join("objects");
        for shard in fs::read_dir(&objects)? {
            let shard = shard?;
            if !shard.file_type()?.is_dir() {
                continue;
            }
            for entry in fs::read_dir(shard.path())? {
                let entry = entry?;
                if let Ok(key) = entry.file_name().to_string_lossy().parse::<Key>() {
                    keys.push(key);
                }
            }
        }
        keys.sort();
        Ok(keys)
    }

    /// Finds the one key starting with `prefix`.
    pub fn resolve_prefix(&self, prefix: &str) -> Result<Key> {
        if prefix.len() < 4 {
            bail!("give at least 4 hex digits of the key, got `{prefix}`");
        }
        let matches: Vec<Key> = self
            .keys()?
            .into_iter()
            .filter(|k| k.hex().starts_with(prefix))
            .collect();
        match matches.as_slice() {
            [one] => Ok(*one),
            [] => bail!(
                "no artifact in {} has a key starting with `{prefix}`",
                self.root.display()
            ),
            many => bail!(
                "`{prefix}` is ambiguous: {} artifacts start with it",
                many.len()
            ),
        }
    }

    /// Deletes an artifact, under its lock so that no reader of a running build is surprised.
    pub fn remove(&self, key: &Key) -> Result<bool> {
        let Some(_lock) = self.try_lock(key)? else {
            return Ok(false);
        };
        let dir = self.artifact_dir(key);
        // Rename first so that the artifact disappears at once, then delete at leisure.
        let doomed =
            self.root
                .join("staging")
                .join(format!("{}.gc.{}", key.hex(), std::process::id()));
        fs::rename(&dir, &doomed)?;
        fs::remove_dir_all(&doomed)?;
        Ok(true)
    }

    /// Staging folders whose key nobody holds: what dead runs left behind.
    pub fn abandoned_staging(&self) -> Result<Vec<PathBuf>> {
        self.sweep_staging(|_| Ok(()))
    }

    /// Deletes what dead runs left in staging, each folder under its key's lock, so that a run
    /// that takes the key meanwhile waits rather than losing the folder it has just begun.
    pub fn remove_abandoned_staging(&self) -> Result<Vec<PathBuf>> {
        self.sweep_staging(|dir| {
            fs::remove_dir_all(dir).with_context(|| format!("cannot remove {}", dir.display()))
        })
    }

    /// Calls `f` on every staging folder whose key this process could lock, holding the lock.
    fn sweep_staging(&self, mut f: impl FnMut(&Path) -> Result<()>) -> Result<Vec<PathBuf>> {
        let mut out = Vec::new();
        for entry in fs::read_dir(self.root.join("staging"))? {
            let entry = entry?;
            let name = entry.file_name().to_string_lossy().to_string();
            let Some(key) = name.split('.').next().and_then(|h| h.parse::<Key>().ok()) else {
                continue;
            };
            let Some(_lock) = self.try_lock(&key)? else {
                continue;
            };
            // Listed before the lock was taken: the holder may have committed it since.
            if entry.path().exists() {
                f(&entry.path())?;
                out.push(entry.path());
            }
        }
        Ok(out)
    }

    /// Bytes used by an artifact folder.
    pub fn size_of(&self, key: &Key) -> u64 {
        dir_size(&self.artifact_dir(key))
    }
}

fn dir_size(path: &Path) -> u64 {
    let Ok(entries) = fs::read_dir(path) else {
        return 0;
    };
    entries
        .flatten()
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => dir_size(&e.path()),
            _ => e.metadata().map(|m| m.len()).unwrap_or(0),
        })
        .sum()
}

/// Writes `bytes` to `path` through a temporary file and a rename: readers see the old or the
/// new contents, never a torn write.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(
        ".{}.{}.{:?}.tmp",
        path.file_name().unwrap_or_default().to_string_lossy(),
        std::process::id(),
        std::thread::current().id()
    ));
    fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
