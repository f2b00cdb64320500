//! An output changes only with its key: every stage kind runs on a tiny fixture and a digest
//! of what it wrote is compared with the one recorded in `tests/digests.json` for its
//! (kind, version). A stage whose output changed without a version bump would leave old
//! artifacts valid under the same keys, and a fresh clone would get other results than a warm
//! cache.
//!
//! The digest covers every output file: bytes as they are, except JSON (parsed, with the keys
//! that hold timings dropped and the cache's and the checkout's folders written as `<cache>` and
//! `<root>`) and, for the libtorch stages, floats rounded to
//! 3 significant digits, and libtorch runs on one thread, so that what is digested is what one
//! machine reproduces.
//!
//! After a deliberate change: bump the stage's version, then record the new digest with
//! `ORCHESTRATE_RECORD_DIGESTS=1 cargo test --test digests`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use orchestrate::engine::Store;
use serde_json::Value as Json;

mod common;

const RECORD_ENV: &str = "ORCHESTRATE_RECORD_DIGESTS";
const DIGESTS: &str = "tests/digests.json";

/// Keys whose values differ between runs of the same code: timings, hosts and where files are.
const VOLATILE: [&str; 3] = ["samples_per_s", "seconds", "frozen_seconds"];

/// Stage kinds whose outputs come from libtorch, digested with rounded floats.
const LIBTORCH: [&str; 3] = ["finetune", "train", "policy"];

/// The peg of `tests/fixtures/digests.yaml` on little work: 3 training frames, 1 epoch, one
/// evaluation frame with a small search. The base model is a narrow GQCNN kept with the
/// fixture (the fixture's own pretraining, once), not the shipped one, so that shipping a new
/// base moves no digest.
const FIXTURE: [&str; 8] = [
    "render.frames=3",
    "finetune.train.epochs=1",
    "finetune.base_model=tests/fixtures/tiny-gqcnn",
    "evaluate.models=[{name: base, model: {folder: tests/fixtures/tiny-gqcnn}, crop_size: 64}, {name: tuned, model: finetuned}]",
    "evaluate.sets=[{name: tiny, camera: train, frames: 1, first_frame: 1000}]",
    "evaluate.policy.seed_samples=40",
    "evaluate.policy.samples_per_iteration=10",
    "evaluate.policy.iterations=1",
];

/// Rounds `x` to `digits` significant digits.
fn round(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// How outputs are made comparable: the folders that stand in paths, and whether floats are
/// rounded.
struct Canon {
    /// (absolute folder, its stand-in), longest first.
    roots: Vec<(String, &'static str)>,
    rounded: bool,
}

impl Canon {
    fn json(&self, v: &Json) -> Json {
        match v {
            Json::Object(m) => Json::Object(
                m.iter()
                    .filter(|(k, _)| !VOLATILE.contains(&k.as_str()))
                    .map(|(k, v)| (k.clone(), self.json(v)))
                    .collect(),
            ),
            Json::Array(a) => Json::Array(a.iter().map(|v| self.json(v)).collect()),
            Json::Number(n) if self.rounded && n.is_f64() => {
                serde_json::json!(round(n.as_f64().unwrap(), 3))
            }
            Json::String(text) => Json::String(
                self.roots
                    .iter()
                    .fold(text.clone(), |t, (dir, name)| t.replace(dir.as_str(), name)),
            ),
            other => other.clone(),
        }
    }
}

/// A safetensors file with every F32 rounded: its header (names, shapes) and the values;
/// tensors of other types (an optimiser's step count) as they are.
fn canonical_safetensors(canon: &Canon, bytes: &[u8]) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: Json = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let data = &bytes[8 + n..];
    let mut out = serde_json::to_vec(&canon.json(&header)).unwrap();
    let tensors = header.as_object().unwrap();
    for (name, t) in tensors.iter().filter(|(k, _)| *k != "__metadata__") {
        let [a, b] = [0, 1].map(|i| t["data_offsets"][i].as_u64().unwrap() as usize);
        if t["dtype"] != "F32" {
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(&data[a..b]);
            continue;
        }
        for chunk in data[a..b].chunks_exact(4) {
            let x = f32::from_le_bytes(chunk.try_into().unwrap()) as f64;
            out.extend_from_slice(&(round(x, 3) as f32).to_le_bytes());
        }
    }
    out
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

/// The digest of one stage instance's output folder.
fn digest_dir(dir: &Path, canon: &Canon) -> blake3::Hash {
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
                serde_json::to_vec(&canon.json(&v)).unwrap()
            }
            Some("safetensors") if canon.rounded => canonical_safetensors(canon, &bytes),
            _ => bytes,
        };
        h.update(name.as_bytes());
        h.update(&(canonical.len() as u64).to_le_bytes());
        h.update(&canonical);
    }
    h.finalize()
}

#[test]
fn every_stage_kind_writes_what_its_version_recorded() {
    // Single-threaded libtorch: its reductions then come out the same on every run.
    // SAFETY: this binary's only test sets them before it starts any thread or process.
    unsafe {
        std::env::set_var("OMP_NUM_THREADS", "1");
        std::env::set_var("MKL_NUM_THREADS", "1");
    }
    let cache = common::scratch("digests");
    let (dag, report) =
        common::run_file(Path::new("tests/fixtures/digests.yaml"), &FIXTURE, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let store = Store::open(&cache).unwrap();
    let mut roots = vec![
        (cache.display().to_string(), "<cache>"),
        (
            std::env::current_dir().unwrap().display().to_string(),
            "<root>",
        ),
    ];
    roots.sort_by_key(|(dir, _)| std::cmp::Reverse(dir.len()));

    // The same fixture as a sweep of two search sizes, for the kinds only a sweep has (its
    // report); the other kinds' labels would change, so they are digested from the first run.
    let mut swept = FIXTURE.to_vec();
    swept.push("sweep={grid: {evaluate.policy.iterations: [1, 2]}}");
    let (sweep_dag, report) =
        common::run_file(Path::new("tests/fixtures/digests.yaml"), &swept, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);

    // Per kind: the digests of its instances, by label.
    let mut by_kind: BTreeMap<String, (u32, blake3::Hasher)> = BTreeMap::new();
    let mut tasks: Vec<_> = dag.graph.node_weights().collect();
    tasks.extend(
        sweep_dag
            .graph
            .node_weights()
            .filter(|t| t.stage.kind() == "sweep-report"),
    );
    tasks.sort_by_key(|t| t.label().to_string());
    for t in tasks {
        let kind = t.stage.kind();
        let canon = Canon {
            roots: roots.clone(),
            rounded: LIBTORCH.contains(&kind),
        };
        let d = digest_dir(&store.out_dir(&t.key), &canon);
        let entry = by_kind
            .entry(kind.to_string())
            .or_insert_with(|| (t.stage.version(), blake3::Hasher::new()));
        entry.1.update(t.label().as_bytes());
        entry.1.update(d.as_bytes());
    }
    let measured: BTreeMap<String, String> = by_kind
        .into_iter()
        .map(|(kind, (version, h))| {
            (
                format!("{kind}@{version}"),
                h.finalize().to_hex().to_string(),
            )
        })
        .collect();
    assert!(
        measured.len() >= 10,
        "the fixture must run every stage kind: {:?}",
        measured.keys()
    );

    let recorded: BTreeMap<String, String> = std::fs::read(DIGESTS)
        .map(|b| serde_json::from_slice(&b).expect("tests/digests.json is a map"))
        .unwrap_or_default();
    let mut problems = Vec::new();
    for (at, digest) in &measured {
        match recorded.get(at) {
            Some(r) if r == digest => {}
            Some(r) => {
                let (kind, version) = at.split_once('@').unwrap();
                problems.push(format!(
                    "stage kind `{kind}` writes other outputs than version {version} recorded \
                     ({} now, {} recorded): bump its version to {} (`fn version` of its stage \
                     in src/stages/), then record the new digest with {RECORD_ENV}=1 cargo test \
                     --test digests",
                    &digest[..12],
                    &r[..12],
                    version.parse::<u32>().unwrap() + 1
                ));
            }
            None => problems.push(format!(
                "no digest recorded for `{at}`: record it with {RECORD_ENV}=1 cargo test --test digests"
            )),
        }
    }
    let changed_versions = problems.iter().any(|p| p.contains("bump its version"));
    if std::env::var_os(RECORD_ENV).is_some() && !changed_versions {
        // Only new versions are recorded; a changed digest under a recorded version stays an error.
        let text = serde_json::to_string_pretty(&measured).unwrap() + "\n";
        std::fs::write(DIGESTS, text).unwrap();
        eprintln!("recorded {} digests in {DIGESTS}", measured.len());
    } else {
        assert!(problems.is_empty(), "\n{}", problems.join("\n"));
    }
    std::fs::remove_dir_all(&cache).unwrap();
}
