//! An output changes only with its key: every stage kind runs on a tiny fixture and a digest
//! of what it wrote is compared with the one recorded in `tests/digests.json` for its
//! (kind, version). A stage whose output changed without a version bump would leave old
//! artifacts valid under the same keys, and a fresh clone would get other results than a warm
//! cache.
//!
//! The digest covers every output file at full precision (`common::digest`), nothing dropped:
//! bytes as they are, except JSON, parsed, with the keys it names (a model's dataset key) masked.
//! The libtorch stages run in exact numerics (the default), whose bytes depend on their key
//! alone, so the digests hold on any CPU with AVX2 and at any `-j` (`tests/numerics.rs` runs
//! them on an emulated CPU of the other vendor); they were recorded on an AMD EPYC (Zen 2, AVX2).
//!
//! After a deliberate change: bump the stage's version, then record the new digest with
//! `ORCHESTRATE_RECORD_DIGESTS=1 cargo test --test digests`.

use std::collections::BTreeMap;
use std::path::Path;

use orchestrate::engine::Store;
use orchestrate::stages::kinds;

mod common;
use common::digest::{FIXTURE, Keys, digest_dir};

/// The assembly fixture's sizes: two frames to train on, a fine-tune of one epoch from the
/// tiny network, per step and over both steps, judged on one frame.
const ASSEMBLY_FIXTURE: [&str; 8] = [
    "render.frames=2",
    "finetune.train.epochs=1",
    "finetune.base_model=tests/fixtures/tiny-gqcnn",
    "evaluate.models=[{name: tuned, model: finetuned}, {name: one, model: assembly}]",
    "evaluate.sets=[{name: tiny, camera: train, frames: 1, first_frame: 1000}]",
    "evaluate.policy.seed_samples=40",
    "evaluate.policy.samples_per_iteration=10",
    "evaluate.policy.iterations=1",
];

const RECORD_ENV: &str = "ORCHESTRATE_RECORD_DIGESTS";
const DIGESTS: &str = "tests/digests.json";

#[test]
fn every_stage_kind_writes_what_its_version_recorded() {
    let cache = common::scratch("digests");
    let (dag, report) =
        common::run_file(Path::new("tests/fixtures/digests.yaml"), &FIXTURE, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let store = Store::open(&cache).unwrap();

    // The same fixture as a sweep of two search sizes, for the kinds only a sweep has (its
    // report); the other kinds' labels would change, so they are digested from the first run.
    let mut swept = FIXTURE.to_vec();
    swept.push("sweep={grid: {evaluate.policy.iterations: [1, 2]}}");
    let (sweep_dag, report) =
        common::run_file(Path::new("tests/fixtures/digests.yaml"), &swept, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);

    // An assembly of two steps, for the kinds only an assembly has; the others are digested
    // from the first run.
    let (assembly_dag, report) = common::run_file(
        Path::new("tests/fixtures/digests-assembly.yaml"),
        &ASSEMBLY_FIXTURE,
        &cache,
    );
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
    tasks.extend(
        assembly_dag
            .graph
            .node_weights()
            .filter(|t| ["isolation", "merge", "episodes"].contains(&t.stage.kind())),
    );
    tasks.sort_by_key(|t| t.label().to_string());
    for t in tasks {
        let kind = t.stage.kind();
        let d = digest_dir(&store.out_dir(&t.key), Keys::Masked);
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
    let digested: Vec<&str> = measured
        .keys()
        .map(|k| k.split('@').next().unwrap())
        .collect();
    let mut registered: Vec<&str> = kinds::KINDS.iter().map(|k| k.name).collect();
    registered.sort();
    assert_eq!(
        digested, registered,
        "the fixtures must run every registered stage kind (src/stages/kinds.rs)"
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
