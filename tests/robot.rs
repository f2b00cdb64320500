//! The robot check on the paper's peg: grasps on the thick part can be placed in the fixture,
//! grasps on the thin part cannot; and labelling by feasibility through the pipeline.

use std::path::Path;

use orchestrate::cli;
use orchestrate::engine::{self, FileHasher, Options, Reporter, Store};
use orchestrate::grasp::record::{GraspRecord, Labels};
use orchestrate::robot::task::{TaskCheck, TaskStage};
use orchestrate::scene::SceneSpec;
use orchestrate::spec::Override;
use orchestrate::stages::{Experiment, FEASIBILITY_OUTPUT, LABEL_OUTPUT, Paper};
use parry3d_f64::math::Pose3;

struct Silent;
impl Reporter for Silent {}

fn run(cache: &Path, sets: &[&str]) -> (engine::Dag, engine::Report) {
    let sets: Vec<Override> =
        orchestrate::spec::parse_sets(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .unwrap();
    let files = FileHasher::open(cache.join("files.json"));
    let (_, dag) = cli::load(&Paper, Path::new("experiments/peg.yaml"), &sets, &files).unwrap();
    let store = Store::open(cache).unwrap();
    let opts = Options {
        jobs: 2,
        keep_going: false,
    };
    let report = engine::scheduler::run(&dag, &store, &opts, &Silent);
    (dag, report)
}

fn output<T: serde::de::DeserializeOwned>(
    cache: &Path,
    dag: &engine::Dag,
    label: &str,
    file: &str,
) -> T {
    let task = dag
        .graph
        .node_weights()
        .find(|t| t.label() == label)
        .unwrap();
    let path = Store::open(cache).unwrap().out_dir(&task.key).join(file);
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn experiment() -> Experiment {
    orchestrate::spec::load::<Experiment>(Path::new("experiments/peg.yaml"), &[]).unwrap()[0]
        .experiment
        .clone()
}

fn task_check(e: &Experiment) -> TaskCheck {
    let solid = e.part.solid().unwrap();
    let pick = SceneSpec::Pick {
        resting: e.pick.resting.clone(),
        position: e.pick.position,
    };
    let place = SceneSpec::Place {
        part_pose: e.place.part_pose.clone(),
        relative_to: e.place.relative_to.clone(),
        obstacles: e.place.obstacles.clone(),
    };
    TaskCheck::new(
        &e.robot,
        &e.gripper,
        &solid,
        &pick.build(&solid).unwrap(),
        &place.build(&solid).unwrap(),
    )
    .unwrap()
}

const THICK_PART_X: f64 = 0.02;

#[test]
fn thick_part_grasps_are_placed_and_thin_part_grasps_hit_the_fixture() {
    let cache = std::env::temp_dir().join(format!("orchestrate-robot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let (dag, report) = run(&cache, &["render=null"]);
    assert!(report.ok(), "{:?}", report.outcomes);
    let labels: Labels = output(&cache, &dag, "peg/label", LABEL_OUTPUT);
    let check = task_check(&experiment());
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
    let cache =
        std::env::temp_dir().join(format!("orchestrate-robot-label-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let (dag, report) = run(&cache, &["render=null", "label.method=feasibility"]);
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

    let cache =
        std::env::temp_dir().join(format!("orchestrate-robot-reach-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let (_, report) = run(
        &cache,
        &[
            "render=null",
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
