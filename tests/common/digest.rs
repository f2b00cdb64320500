//! Digests of stage outputs at full precision, for the tests that compare bytes
//! (`tests/digests.rs`, `tests/numerics.rs`): every file as its bytes, except JSON, parsed, with
//! the keys that hold timings dropped and the folders a run lies in written as `<cache>` and
//! `<root>`.

use std::path::{Path, PathBuf};

use serde_json::Value as Json;

/// The peg of `tests/fixtures/digests.yaml` on little work: 3 training frames, 1 epoch, one
/// evaluation frame with a small search. The base model is a narrow GQCNN kept with the
/// fixture (the fixture's own pretraining, once), not the shipped one, so that shipping a new
/// base moves no digest. `scripts/numerics-matrix` runs the same.
pub const FIXTURE: [&str; 8] = [
    "render.frames=3",
    "finetune.train.epochs=1",
    "finetune.base_model=tests/fixtures/tiny-gqcnn",
    "evaluate.models=[{name: base, model: {folder: tests/fixtures/tiny-gqcnn}, crop_size: 64}, {name: tuned, model: finetuned}]",
    "evaluate.sets=[{name: tiny, camera: train, frames: 1, first_frame: 1000}]",
    "evaluate.policy.seed_samples=40",
    "evaluate.policy.samples_per_iteration=10",
    "evaluate.policy.iterations=1",
];

/// Keys whose values differ between runs of the same code: timings.
const VOLATILE: [&str; 3] = ["samples_per_s", "seconds", "frozen_seconds"];

/// Every key (64 hex digits: in a staging or object folder's path, in a model's provenance)
/// as `<key>`, an object folder `objects/ab/<key>`. Keys change with every upstream version, and an output that names one (a job's
/// dataset path, the dataset key a model came from) is still the same output of its own kind
/// and version.
fn without_keys(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut run = String::new();
    for c in text.chars().chain(std::iter::once('\0')) {
        if c.is_ascii_hexdigit() {
            run.push(c);
            continue;
        }
        if run.len() == 64 {
            // An object folder's shard (`objects/ab/`) is the key's first two digits.
            let shard = out.len().checked_sub(3).filter(|&i| {
                let tail = out.as_bytes()[i..].to_vec();
                tail[0].is_ascii_hexdigit() && tail[1].is_ascii_hexdigit() && tail[2] == b'/'
            });
            if let Some(i) = shard {
                out.truncate(i);
            }
            out.push_str("<key>");
        } else {
            out.push_str(&run);
        }
        run.clear();
        if c != '\0' {
            out.push(c);
        }
    }
    out
}

/// How outputs are made comparable: the folders that stand in paths.
pub struct Canon {
    /// (absolute folder, its stand-in), longest first.
    roots: Vec<(String, &'static str)>,
}

impl Canon {
    /// For outputs of a run into `cache` from the checkout the test runs in.
    pub fn new(cache: &Path) -> Self {
        let mut roots = vec![
            (cache.display().to_string(), "<cache>"),
            (
                std::env::current_dir().unwrap().display().to_string(),
                "<root>",
            ),
        ];
        roots.sort_by_key(|(dir, _)| std::cmp::Reverse(dir.len()));
        Canon { roots }
    }

    fn json(&self, v: &Json) -> Json {
        match v {
            Json::Object(m) => Json::Object(
                m.iter()
                    .filter(|(k, _)| !VOLATILE.contains(&k.as_str()))
                    .map(|(k, v)| (k.clone(), self.json(v)))
                    .collect(),
            ),
            Json::Array(a) => Json::Array(a.iter().map(|v| self.json(v)).collect()),
            Json::String(text) => Json::String(without_keys(
                &self
                    .roots
                    .iter()
                    .fold(text.clone(), |t, (dir, name)| t.replace(dir.as_str(), name)),
            )),
            other => other.clone(),
        }
    }

    /// The digest of one stage instance's output folder.
    pub fn digest_dir(&self, dir: &Path) -> blake3::Hash {
        let mut h = blake3::Hasher::new();
        for path in files_under(dir) {
            let name = path
                .strip_prefix(dir)
                .unwrap()
                .to_string_lossy()
                .to_string();
            let bytes = std::fs::read(&path).unwrap();
            let canonical = match path.extension().and_then(|e| e.to_str()) {
                Some("json") => {
                    let v: Json = serde_json::from_slice(&bytes).unwrap();
                    serde_json::to_vec(&self.json(&v)).unwrap()
                }
                _ => bytes,
            };
            h.update(name.as_bytes());
            h.update(&(canonical.len() as u64).to_le_bytes());
            h.update(&canonical);
        }
        h.finalize()
    }
}

fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(files_under(&path));
        } else {
            out.push(path);
        }
    }
    out.sort();
    out
}
