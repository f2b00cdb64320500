//! Digests of stage outputs at full precision, for the tests that compare bytes
//! (`tests/digests.rs`, `tests/numerics.rs`): every file as its bytes, nothing dropped (an
//! artifact holds no timing, host or path: two builds of one key agree on every byte), and
//! for the recorded digests the keys written in JSON files masked.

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

/// Every key (64 hex digits, in a model's provenance) as `<key>`. Keys change with every
/// upstream version, and an output that names one (the dataset key a model came from) is still
/// the same output of its own kind and version.
fn without_keys(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut run = String::new();
    for c in text.chars().chain(std::iter::once('\0')) {
        if c.is_ascii_hexdigit() {
            run.push(c);
            continue;
        }
        if run.len() == 64 {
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

/// How keys written in outputs are digested.
#[derive(Clone, Copy, PartialEq)]
pub enum Keys {
    /// As written: two builds of one key must agree on every byte.
    AsWritten,
    /// As `<key>`: the digest of a kind's version outlives changes upstream (a dataset key in a
    /// model's provenance moves with every version of the stages before it).
    Masked,
}

/// Every string of a JSON value with its keys masked.
fn masked(v: &Json) -> Json {
    match v {
        Json::Object(m) => Json::Object(m.iter().map(|(k, v)| (k.clone(), masked(v))).collect()),
        Json::Array(a) => Json::Array(a.iter().map(masked).collect()),
        Json::String(text) => Json::String(without_keys(text)),
        other => other.clone(),
    }
}

/// The digest of one stage instance's output folder: every file, by its name and its bytes
/// (under `Keys::Masked`, JSON files parsed and written again with their keys masked).
pub fn digest_dir(dir: &Path, keys: Keys) -> blake3::Hash {
    let mut h = blake3::Hasher::new();
    for path in files_under(dir) {
        let name = path
            .strip_prefix(dir)
            .unwrap()
            .to_string_lossy()
            .to_string();
        let bytes = std::fs::read(&path).unwrap();
        let canonical = match path.extension().and_then(|e| e.to_str()) {
            Some("json") if keys == Keys::Masked => {
                let v: Json = serde_json::from_slice(&bytes).unwrap();
                serde_json::to_vec(&masked(&v)).unwrap()
            }
            _ => bytes,
        };
        h.update(name.as_bytes());
        h.update(&(canonical.len() as u64).to_le_bytes());
        h.update(&canonical);
    }
    h.finalize()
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
