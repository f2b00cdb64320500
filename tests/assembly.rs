//! An assembly of several parts in assembly order (`experiments/assembly.yaml`): one step per
//! part, labelled `assembly@<part>/...`, each place scene holding the fixture and exactly the
//! parts placed before it.

use std::path::Path;

use orchestrate::engine::{FileHasher, Output};

mod common;

const FILE: &str = "experiments/assembly.yaml";

/// The names of the obstacles in a step's place scene, as its `sample.place` key covers them.
fn place_obstacles(dag: &orchestrate::engine::Dag, step: &str) -> Vec<String> {
    let label = format!("assembly@{step}/sample.place");
    let task = dag.task(dag.by_label(&label).unwrap_or_else(|| panic!("no {label}")));
    let params = task.stage.params();
    params["scene"]["place"]["obstacles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn each_step_samples_and_labels_its_part_among_the_fixture_and_the_earlier_parts() {
    let cache = common::scratch("assembly");
    let (dag, report) = common::run_file(
        Path::new(FILE),
        &["render=null", "finetune=null", "evaluate=null"],
        &cache,
    );
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(
        report.built(),
        9,
        "sample.pick, sample.place and label of three steps"
    );
    assert_eq!(place_obstacles(&dag, "block"), ["platform"]);
    assert_eq!(place_obstacles(&dag, "peg"), ["platform", "block"]);
    assert_eq!(
        place_obstacles(&dag, "collar"),
        ["platform", "block", "peg"]
    );
    // The block is a mesh: its file enters the later steps' place scenes by content.
    let peg_place = dag.task(dag.by_label("assembly@peg/sample.place").unwrap());
    assert!(
        peg_place.inputs.iter().any(|i| i.role == "obstacle.block"),
        "{:?}",
        peg_place.inputs.iter().map(|i| &i.role).collect::<Vec<_>>()
    );
    for step in ["block", "peg", "collar"] {
        let labels = orchestrate::stages::LabelOutput::at(&common::out_dir(
            &cache,
            &dag,
            &format!("assembly@{step}/label"),
        ))
        .labels()
        .unwrap();
        assert!(!labels.valid.is_empty(), "{step}: no valid pick grasp");
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// A product of ten parts, each a box stacked on the one before, passes `check` with ten steps.
#[test]
fn a_ten_part_assembly_loads_as_ten_steps() {
    let dir = common::scratch("assembly-ten");
    let mut parts = String::new();
    for i in 0..10 {
        let relative = if i == 0 {
            "pose: {position: [0, 0, 0.11]}".to_string()
        } else {
            format!(
                "relative_to: p{}\n      pose: {{position: [0, 0, 0.02]}}",
                i - 1
            )
        };
        parts.push_str(&format!(
            "    - name: p{i}\n      part: {{parts: [{{shape: {{box: {{size: [0.04, 0.04, 0.02]}}}}}}]}}\n      {relative}\n      pick: {{sampling: {{runs: 1, grasps_per_run: 2}}}}\n      place_sampling: {{runs: 1, grasps_per_run: 2}}\n"
        ));
    }
    let file = dir.join("ten.yaml");
    std::fs::write(
        &file,
        format!(
            "seed: 1\nassembly:\n  pose: {{position: [0.5, 0.3, 0]}}\n  fixture: [{{name: platform, size: [0.2, 0.2, 0.1], pose: {{position: [0, 0, 0.05]}}}}]\n  parts:\n{parts}"
        ),
    )
    .unwrap();
    let files = FileHasher::open(dir.join("files.json"));
    let loaded = common::load(&file, &[], &files).unwrap();
    let steps: std::collections::BTreeSet<String> = loaded
        .dag
        .graph
        .node_weights()
        .map(|t| t.label().split('/').next().unwrap().to_string())
        .collect();
    assert_eq!(steps.len(), 10, "{steps:?}");
    assert!(steps.contains("ten@p9"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The three steps on little work (the digests fixture's sizes), then the episodes: each model
/// and set has the assembly's row, under both criteria, consistent with the steps' own trials.
#[test]
fn the_episodes_chain_every_steps_trials_in_assembly_order() {
    let cache = common::scratch("assembly-episodes");
    let sets = [
        "render.frames=4",
        "finetune.train.epochs=1",
        "finetune.base_model=tests/fixtures/tiny-gqcnn",
        "evaluate.models=[{name: base, model: {folder: tests/fixtures/tiny-gqcnn}, crop_size: 64}, {name: tuned, model: finetuned}]",
        "evaluate.sets=[{name: tiny, camera: train, frames: 3, first_frame: 1000}]",
        "evaluate.policy.seed_samples=40",
        "evaluate.policy.samples_per_iteration=10",
        "evaluate.policy.iterations=1",
    ];
    let (dag, report) = common::run_file(Path::new(FILE), &sets, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let out = orchestrate::stages::EpisodesOutput::at(&common::out_dir(
        &cache,
        &dag,
        "assembly/episodes",
    ));
    let entries = out.entries().unwrap();
    assert_eq!(entries.len(), 4, "two models, one set, two criteria");
    for e in &entries {
        let steps: Vec<&str> = e.episodes.steps.iter().map(|(s, _)| s.as_str()).collect();
        assert_eq!(steps, ["block", "peg", "collar"]);
        assert_eq!(e.episodes.episodes.len(), 3);
        let built = e.episodes.assembly.successes;
        assert!(e.alone.iter().all(|(_, r)| r.successes >= built), "{e:?}");
        for ep in &e.episodes.episodes {
            assert_eq!(ep.frames, [1000 + ep.frames[0] - 1000; 3]);
            assert_eq!(ep.failed_at.is_none(), ep.placed == 3, "{ep:?}");
        }
    }
    let table = std::fs::read_to_string(
        common::out_dir(&cache, &dag, "assembly/episodes").join("episodes.md"),
    )
    .unwrap();
    assert!(
        table.contains("| **the assembly** (every step, in order) |"),
        "{table}"
    );
    let _ = std::fs::remove_dir_all(&cache);
}
