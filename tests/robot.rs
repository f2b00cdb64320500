//! The robot check on the paper's peg: grasps on the thick part can be placed in the fixture,
//! grasps on the thin part cannot; and labelling by feasibility through the pipeline.

use std::path::Path;

use orchestrate::engine;
use orchestrate::grasp::record::{GraspRecord, Labels};
use orchestrate::robot::task::TaskStage;
use orchestrate::stages::{FEASIBILITY_OUTPUT, LABEL_OUTPUT};
use parry3d_f64::math::Pose3;

mod common;
use common::output;

fn run(cache: &Path, sets: &[&str]) -> (engine::Dag, engine::Report) {
    common::run_file(Path::new("experiments/peg.yaml"), sets, cache)
}

const THICK_PART_X: f64 = 0.02;

#[test]
fn thick_part_grasps_are_placed_and_thin_part_grasps_hit_the_fixture() {
    let cache = common::scratch("robot");
    let (dag, report) = run(&cache, &["render=null", "finetune=null", "evaluate=null"]);
    assert!(report.ok(), "{:?}", report.outcomes);
    let labels: Labels = output(&cache, &dag, "peg/label", LABEL_OUTPUT);
    let check = common::peg().feasibility().unwrap().task_check().unwrap();
    let outcome = |g: &GraspRecord| check.check(&Pose3::from(&g.pose), g.width);

    let thick: Vec<_> = labels.valid.iter().map(outcome).collect();
    assert!(
        thick.iter().any(|o| o.success),
        "no thick-part grasp was placed: {thick:#?}"
    );
    let thin: Vec<&GraspRecord> = labels
        .invalid
        .iter()
        .filter(|g| g.pose.position[0] < THICK_PART_X)
        .collect();
    assert!(!thin.is_empty());
    for g in thin {
        let o = outcome(g);
        assert!(!o.success);
        if o.failed_stage == Some(TaskStage::Place) {
            let reason = o.reason.unwrap();
            assert!(
                reason.contains("block") || reason.contains("table") || reason.contains("platform"),
                "{reason}"
            );
        } else {
            // Some thin-part grasps cannot even be picked; none gets past the place.
            assert!(
                matches!(
                    o.failed_stage,
                    Some(TaskStage::Grasp | TaskStage::Approach | TaskStage::Lift)
                ),
                "{o:?}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn labelling_by_feasibility_keeps_exactly_the_placeable_grasps() {
    let cache = common::scratch("robot-label");
    let (dag, report) = run(
        &cache,
        &[
            "render=null",
            "finetune=null",
            "evaluate=null",
            "label.method=feasibility",
        ],
    );
    assert!(report.ok(), "{:?}", report.outcomes);
    // No place grasps are sampled for this method.
    assert!(
        dag.graph
            .node_weights()
            .all(|t| t.label() != "peg/sample.place")
    );
    let labels: Labels = output(&cache, &dag, "peg/label", LABEL_OUTPUT);
    assert!(!labels.valid.is_empty(), "{:?}", labels.counts);
    for g in &labels.valid {
        assert!(g.pose.position[0] >= THICK_PART_X - 1e-6, "{g:?}");
    }
    let checked: Vec<serde_json::Value> = output(&cache, &dag, "peg/label", FEASIBILITY_OUTPUT);
    assert_eq!(checked.len(), labels.valid.len() + labels.invalid.len());
    assert!(
        checked
            .iter()
            .any(|c| c["outcome"]["failed_stage"] == "place")
    );
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn bad_robot_settings_are_reported_where_they_are_written() {
    let check = |set: &str| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_orchestrate"))
            .args(["check", "experiments/peg.yaml", "--set", set])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = check("robot.margin=-0.01");
    assert!(
        err.contains("robot.margin: the safety margin must be zero or more"),
        "{err}"
    );
    let err = check("robot.base.position=[0, 0, -0.2]");
    assert!(
        err.contains("robot.base: the base is 0.2 m below the table top"),
        "{err}"
    );

    let cache = common::scratch("robot-reach");
    let (_, report) = run(
        &cache,
        &[
            "render=null",
            "finetune=null",
            "evaluate=null",
            "label.method=feasibility",
            "place={part_pose: {position: [1.6, 0.3, 0.15], rpy_deg: [0, -90, 0]}, sampling: {runs: 1, grasps_per_run: 1}}",
        ],
    );
    let failure = format!("{:?}", report.outcomes);
    assert!(
        failure.contains("place: the part is")
            && failure.contains("the Panda reaches about 1.018 m"),
        "{failure}"
    );
    let _ = std::fs::remove_dir_all(&cache);
}
