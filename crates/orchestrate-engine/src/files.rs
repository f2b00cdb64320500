//! Input files enter keys by content. Hashing a large mesh or model on every run would make a
//! no-op run slow, so hashes are memoised by what `stat` says: path, size, modification time
//! and inode. Touching a file without changing it costs one re-hash and reruns nothing.
//!
//! As in git's "racy" index entries, a memo is trusted only for files whose modification time
//! lies safely before the moment they were hashed: a file rewritten within the same timestamp
//! tick at the same size would otherwise look unchanged.

use std::collections::BTreeMap;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::key::Key;
use super::store::write_atomically;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct Stat {
    size: u64,
    mtime_ns: i128,
    inode: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Memo {
    stat: Stat,
    key: Key,
    hashed_at_ns: i128,
}

/// Filesystem timestamps are coarser than nanoseconds; this is a generous bound on the tick.
const RACY_WINDOW_NS: i128 = 2_000_000_000;

pub struct FileHasher {
    memo_path: PathBuf,
    memo: Mutex<BTreeMap<PathBuf, Memo>>,
    /// Files read since opening; the memo needs saving exactly when this is not zero.
    hashed: std::sync::atomic::AtomicU64,
}

impl FileHasher {
    /// Loads the memo at `memo_path`; a missing or unreadable memo only costs re-hashing.
    pub fn open(memo_path: PathBuf) -> Self {
        let memo = std::fs::read(&memo_path)
            .ok()
            .and_then(|bytes| serde_json::from_slice(&bytes).ok())
            .unwrap_or_default();
        FileHasher {
            memo_path,
            memo: Mutex::new(memo),
            hashed: std::sync::atomic::AtomicU64::new(0),
        }
    }

    /// The content key of `path`, read from disk only when its stat changed.
    pub fn key(&self, path: &Path) -> Result<Key> {
        let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        let meta =
            std::fs::metadata(&abs).with_context(|| format!("cannot read {}", abs.display()))?;
        if !meta.is_file() {
            anyhow::bail!("{} is not a file", abs.display());
        }
        let stat = Stat {
            size: meta.len(),
            mtime_ns: meta.mtime() as i128 * 1_000_000_000 + meta.mtime_nsec() as i128,
            inode: meta.ino(),
        };
        if let Some(m) = self.memo.lock().unwrap().get(&abs) {
            if m.stat == stat && stat.mtime_ns + RACY_WINDOW_NS < m.hashed_at_ns {
                return Ok(m.key);
            }
        }
        let hashed_at_ns = now_ns();
        let key = hash_file(&abs)?;
        self.hashed
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.memo.lock().unwrap().insert(
            abs,
            Memo {
                stat,
                key,
                hashed_at_ns,
            },
        );
        Ok(key)
    }

    /// How many files were actually read since opening.
    pub fn files_hashed(&self) -> u64 {
        self.hashed.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Writes the memo back if it changed.
    pub fn save(&self) -> Result<()> {
        if self.files_hashed() == 0 {
            return Ok(());
        }
        let bytes = serde_json::to_vec(&*self.memo.lock().unwrap())?;
        write_atomically(&self.memo_path, &bytes)
    }
}

fn now_ns() -> i128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0)
}

fn hash_file(path: &Path) -> Result<Key> {
    let mut file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut hasher = blake3::Hasher::new();
    std::io::copy(&mut file, &mut hasher)
        .with_context(|| format!("cannot read {}", path.display()))?;
    Ok(Key(*hasher.finalize().as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::key::content_key;

    #[test]
    fn memo_skips_unchanged_files_and_catches_edits() {
        let dir = std::env::temp_dir().join(format!("orchestrate-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("mesh.stl");
        std::fs::write(&file, b"solid a").unwrap();
        let an_hour_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        let set_old = |f: &Path| {
            std::fs::File::options()
                .write(true)
                .open(f)
                .unwrap()
                .set_modified(an_hour_ago)
                .unwrap()
        };
        set_old(&file);
        let memo = dir.join("memo.json");
        let hasher = FileHasher::open(memo.clone());
        assert_eq!(hasher.key(&file).unwrap(), content_key(b"solid a"));
        hasher.save().unwrap();

        let again = FileHasher::open(memo.clone());
        assert_eq!(again.key(&file).unwrap(), content_key(b"solid a"));
        assert_eq!(again.files_hashed(), 0);

        std::fs::write(&file, b"solid b").unwrap();
        assert_eq!(again.key(&file).unwrap(), content_key(b"solid b"));
        assert_eq!(again.files_hashed(), 1);

        // A file modified just before hashing is re-hashed until its timestamp is safely old.
        let fresh = dir.join("fresh.obj");
        std::fs::write(&fresh, b"v 0 0 0").unwrap();
        again.key(&fresh).unwrap();
        again.key(&fresh).unwrap();
        assert_eq!(again.files_hashed(), 3);
        assert!(again.key(&dir.join("missing")).is_err());
    }
}
