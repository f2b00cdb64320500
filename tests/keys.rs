//! The keys of the shipped experiments, against `tests/keys.json`: a refactor of the stage
//! layer (schema, wiring, parameter types) must move no key, or every cache, the shipped
//! model's manifest and the README's figures would be rebuilt. A change that is meant to move
//! keys (a version bump, a new parameter, an edited experiment) records them again with
//! `ORCHESTRATE_RECORD_KEYS=1 cargo test --test keys`.

use std::collections::BTreeMap;
use std::path::Path;

use orchestrate::engine::FileHasher;
use orchestrate::stages::Paper;

mod common;

const RECORD_ENV: &str = "ORCHESTRATE_RECORD_KEYS";
const KEYS: &str = "tests/keys.json";
const EXPERIMENTS: [&str; 3] = [
    "experiments/peg.yaml",
    "experiments/pretrain.yaml",
    "experiments/peg-tolerance-sweep.yaml",
];

#[test]
fn the_shipped_experiments_keep_their_keys() {
    let cache = common::scratch("keys");
    let files = FileHasher::open(cache.join("files.json"));
    let mut measured: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for file in EXPERIMENTS {
        let (_, dag) = orchestrate::cli::load(&Paper, Path::new(file), &[], &files).unwrap();
        let keys = measured.entry(file.to_string()).or_default();
        for task in dag.graph.node_weights() {
            for label in &task.labels {
                keys.insert(label.clone(), task.key.hex());
            }
        }
    }
    if std::env::var_os(RECORD_ENV).is_some() {
        std::fs::write(
            KEYS,
            serde_json::to_string_pretty(&measured).unwrap() + "\n",
        )
        .unwrap();
        eprintln!(
            "recorded the keys of {} experiments in {KEYS}",
            measured.len()
        );
        return;
    }
    let recorded: BTreeMap<String, BTreeMap<String, String>> =
        serde_json::from_slice(&std::fs::read(KEYS).unwrap()).unwrap();
    let mut moved = Vec::new();
    for (file, keys) in &measured {
        for (label, key) in keys {
            match recorded.get(file).and_then(|r| r.get(label)) {
                Some(r) if r == key => {}
                Some(r) => moved.push(format!("{file}: {label}: {} -> {}", &r[..12], &key[..12])),
                None => moved.push(format!("{file}: {label}: new")),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&cache);
    assert!(
        moved.is_empty(),
        "keys moved (a refactor must move none; if this change is meant to, record them with \
         {RECORD_ENV}=1 cargo test --test keys):\n{}",
        moved.join("\n")
    );
}
