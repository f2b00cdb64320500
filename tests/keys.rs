//! The keys of the shipped experiments, against `tests/keys.json`: a refactor of the stage
//! layer (schema, wiring, parameter types) must move no key, or every cache, the shipped
//! model's manifest and the results pages' figures would be rebuilt. A change that is meant to move
//! keys (a version bump, a new parameter, an edited experiment) records them again with
//! `ORCHESTRATE_RECORD_KEYS=1 cargo test --test keys`.

use std::collections::BTreeMap;
use std::path::Path;

use orchestrate::engine::FileHasher;
use orchestrate::stages::AssemblyPipeline;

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
        let dag = orchestrate::load::load(&AssemblyPipeline, Path::new(file), &[], &files)
            .unwrap()
            .dag;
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

/// Why `file` with `sets` does not load.
fn load_error(file: &str, sets: &[&str], files: &FileHasher) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let sets = orchestrate::spec::parse_sets(&sets).unwrap();
    match orchestrate::load::load(&AssemblyPipeline, Path::new(file), &sets, files) {
        Ok(_) => panic!("{file} loaded"),
        Err(e) => format!("{e:#}"),
    }
}

/// Every stage instance's key, by label, of `file` with `sets`.
fn keys_of(file: &str, sets: &[&str], files: &FileHasher) -> BTreeMap<String, String> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let sets = orchestrate::spec::parse_sets(&sets).unwrap();
    let dag = orchestrate::load::load(&AssemblyPipeline, Path::new(file), &sets, files)
        .unwrap()
        .dag;
    dag.graph
        .node_weights()
        .flat_map(|t| t.labels.iter().map(|l| (l.clone(), t.key.hex())))
        .collect()
}

#[test]
fn the_device_enters_a_key_only_through_the_numerics_class() {
    let cache = common::scratch("device-keys");
    let files = FileHasher::open(cache.join("files.json"));
    for (file, setting) in [
        ("experiments/pretrain.yaml", "pretrain.train"),
        ("experiments/peg.yaml", "finetune.train"),
    ] {
        // Exact numerics run on the CPU whatever the device says, and refuse a GPU.
        let auto = keys_of(file, &[], &files);
        let cpu = format!("{setting}.device=cpu");
        assert_eq!(keys_of(file, &[&cpu], &files), auto, "{file} with {cpu}");
        let cuda = format!("{setting}.device=cuda");
        let err = load_error(file, &[&cuda], &files);
        assert!(err.contains("numerics: fast"), "{file} with {cuda}: {err}");
        // Fast numerics name the device: a GPU's key is not a CPU's.
        let fast = format!("{setting}.numerics=fast");
        let fast_cpu = keys_of(file, &[&fast, &cpu], &files);
        assert_ne!(fast_cpu, auto, "{file} with {fast}");
        assert_ne!(keys_of(file, &[&fast, &cuda], &files), fast_cpu);
    }
    // A setting that is part of the recipe does move them.
    let lr = keys_of(
        "experiments/pretrain.yaml",
        &["pretrain.train.base_lr=0.02"],
        &files,
    );
    assert_ne!(lr, keys_of("experiments/pretrain.yaml", &[], &files));
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn a_replicate_retrains_and_keeps_the_grasps_and_the_evaluation_frames() {
    let cache = common::scratch("replicate-keys");
    let files = FileHasher::open(cache.join("files.json"));
    let first = keys_of("experiments/peg.yaml", &[], &files);
    assert_eq!(
        keys_of("experiments/peg.yaml", &["replicate=0"], &files),
        first,
        "replicate 0 is the experiment as it was"
    );
    let second = keys_of("experiments/peg.yaml", &["replicate=1"], &files);
    let third = keys_of("experiments/peg.yaml", &["replicate=2"], &files);
    // What a replicate redraws is the training render; everything built from it moves with
    // it, and nothing else does.
    let dag = orchestrate::load::load(
        &AssemblyPipeline,
        Path::new("experiments/peg.yaml"),
        &[],
        &files,
    )
    .unwrap()
    .dag;
    let render = dag
        .graph
        .node_indices()
        .find(|&i| dag.task(i).label() == "peg/render")
        .unwrap();
    let mut moved = std::collections::BTreeSet::new();
    let mut downstream = petgraph::visit::Dfs::new(&dag.graph, render);
    while let Some(i) = downstream.next(&dag.graph) {
        moved.insert(dag.task(i).label().to_string());
    }
    assert!(moved.contains("peg/finetune") && !moved.contains("peg/label"));
    for (label, key) in &first {
        let shared = !moved.contains(label);
        assert_eq!(&second[label] == key, shared, "{label}");
        assert_eq!(second[label] == third[label], shared, "{label}");
    }
    let _ = std::fs::remove_dir_all(&cache);
}
