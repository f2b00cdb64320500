//! The robot check on the paper's peg: grasps on the thick part can be placed in the fixture,
//! grasps on the thin part cannot; and labelling by feasibility through the pipeline.

use std::path::Path;

use orchestrate::engine;
use orchestrate::engine::Output;
use orchestrate::evaluate::Criterion;
use orchestrate::evaluate::{Evaluator, Step, Verdict};
use orchestrate::grasp::record::GraspRecord;
use orchestrate::grasp::sampler::SamplerConfig;
use orchestrate::robot::kinematics::tcp;
use orchestrate::robot::pick_place::{PickPlaceCheck, PickPlaceOutcome, PickPlaceStep, Reason};
use orchestrate::stages::LabelOutput;
use parry3d_f64::math::Pose3;

mod common;
use common::out_dir;

fn run(cache: &Path, sets: &[&str]) -> (engine::Dag, engine::Outcomes) {
    common::run_file(Path::new("experiments/peg.yaml"), sets, cache)
}

const THICK_PART_X: f64 = 0.02;

#[test]
fn thick_part_grasps_are_placed_and_thin_part_grasps_hit_the_fixture() {
    let cache = common::scratch("robot");
    let (dag, report) = run(&cache, &["render=null", "finetune=null", "evaluate=null"]);
    assert!(report.ok(), "{:?}", report.outcomes);
    let labels = LabelOutput::at(&out_dir(&cache, &dag, "peg/label"))
        .labels()
        .unwrap();
    let check = common::peg()
        .feasibility()
        .unwrap()
        .pick_place_check()
        .unwrap();
    let outcome = |g: &GraspRecord| check.check(&Pose3::from(&g.pose), g.width);

    let thick: Vec<_> = labels.valid.iter().map(outcome).collect();
    assert!(
        thick.iter().any(PickPlaceOutcome::is_placed),
        "no thick-part grasp was placed: {thick:#?}"
    );
    for g in labels.valid.iter().chain(&labels.invalid) {
        motion_is_the_checked_one(&check, g);
    }
    let thin: Vec<&GraspRecord> = labels
        .invalid
        .iter()
        .filter(|g| g.pose.position[0] < THICK_PART_X)
        .collect();
    assert!(!thin.is_empty());
    for g in thin {
        let o = outcome(g);
        let failure = o.failure().expect("a thin-part grasp is never placed");
        if failure.step == PickPlaceStep::Place {
            // The hand or the carried part meets the fixture, the platform or the table.
            match &failure.reason {
                Reason::Collision { obstacle, .. } => assert!(
                    ["block", "table", "platform"]
                        .iter()
                        .any(|o| obstacle.contains(o)),
                    "{failure}"
                ),
                _ => panic!("{failure}"),
            }
        } else {
            // Some thin-part grasps cannot even be picked; none gets past the place.
            assert!(failure.step.is_pick(), "{o:?}");
        }
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// The motion beside a check's outcome: the same outcome; the arm's TCP at every waypoint;
/// a placed grasp's poses in the robot's order of travel, the part resting, carried at the
/// grasp, then placed; a failed one ending where its collision stopped it.
fn motion_is_the_checked_one(check: &PickPlaceCheck, g: &GraspRecord) {
    use PickPlaceStep::*;
    let t_object_tcp = Pose3::from(&g.pose);
    let (outcome, motion) = check.check_with_motion(&t_object_tcp, g.width);
    assert_eq!(outcome, check.check(&t_object_tcp, g.width));
    let arm = check.arm();
    for w in &motion.waypoints {
        let fk = arm.t_world_base * tcp(&w.q);
        assert!(
            (fk.translation - w.t_world_tcp.translation).length() < 1e-6,
            "{w:?}"
        );
        if matches!(w.step, Lift | Lower | Place) {
            let carried = w.t_world_tcp * t_object_tcp.inverse();
            assert!((carried.translation - w.t_world_object.translation).length() < 1e-9);
        }
    }
    match outcome.failure() {
        None => {
            let steps: Vec<PickPlaceStep> = motion.waypoints.iter().map(|w| w.step).collect();
            let mut expected = vec![Approach; 10];
            expected.extend([Grasp, Lift, Lower, Lower, Lower, Place]);
            expected.extend([Retreat; 13]);
            assert_eq!(steps, expected);
            let w = &motion.waypoints;
            let grasp = w[10].t_world_tcp.translation;
            assert!(((w[0].t_world_tcp.translation - grasp).length() - 0.10).abs() < 1e-9);
            assert!(((w[9].t_world_tcp.translation - grasp).length() - 0.01).abs() < 1e-9);
            assert!((w[15].t_world_tcp.translation - w[12].t_world_tcp.translation).z < 0.0);
            assert!(motion.collision.is_none() && motion.hand_alone.is_none());
        }
        Some(failure) => {
            assert_eq!(motion.collision, failure.collision(), "{failure}");
            // A collision is shown where it happened: the hand alone, or the last waypoint.
            if motion.collision.is_some() && motion.hand_alone.is_none() {
                let last = motion.waypoints.last().expect("a colliding pose");
                assert_eq!(last.step, failure.step, "{failure}");
            }
        }
    }
}

/// The peg's pick grasps judged by the evaluation's two criteria, with friction `friction`
/// for the hold: (grasp, geometric, physical).
fn judged(labels: &[&GraspRecord], friction: f64) -> Vec<(GraspRecord, Verdict, Verdict)> {
    let e = common::peg();
    let assembly = e.assembly().unwrap().unwrap();
    let solid = assembly.part.solid().unwrap();
    let pick = assembly.pick_scene().build(&solid).unwrap();
    let place = assembly.place_scene().build(&solid).unwrap();
    let sampler = SamplerConfig {
        friction,
        ..e.sampler.clone()
    };
    let evaluator = Evaluator {
        solid: &solid,
        gripper: &e.gripper,
        sampler: &sampler,
        robot: &e.robot,
        place: &place,
        dynamics: None,
    };
    labels
        .iter()
        .map(|g| {
            let j = evaluator
                .judge(pick.t_world_object, &Pose3::from(&g.pose))
                .unwrap();
            (
                (*g).clone(),
                j.verdict(Criterion::GEOMETRIC).clone(),
                j.verdict(Criterion::PHYSICAL).clone(),
            )
        })
        .collect()
}

#[test]
fn a_grasp_that_does_not_hold_fails_only_the_physical_criterion() {
    let cache = common::scratch("robot-criteria");
    let (dag, report) = run(&cache, &["render=null", "finetune=null", "evaluate=null"]);
    assert!(report.ok(), "{:?}", report.outcomes);
    let labels = LabelOutput::at(&out_dir(&cache, &dag, "peg/label"))
        .labels()
        .unwrap();
    let valid: Vec<&GraspRecord> = labels.valid.iter().collect();
    // At the task's friction some valid grasps pass both criteria.
    let at_task = judged(&valid, 0.5);
    let held_and_placed: Vec<&GraspRecord> = at_task
        .iter()
        .filter(|(_, g, p)| g.place && p.place)
        .map(|(grasp, ..)| grasp)
        .collect();
    assert!(!held_and_placed.is_empty(), "{at_task:#?}");
    // Without friction two contacts never hold the part: the same grasps fail the physical
    // criterion at the close, and the geometric one, which asks nothing of the hold, still
    // places them.
    for (grasp, geometric, physical) in judged(&held_and_placed, 0.0) {
        assert!(geometric.place, "{grasp:?}: {geometric:?}");
        assert_eq!(
            physical.failed,
            Some(Step::CLOSE),
            "{grasp:?}: {physical:?}"
        );
        assert_eq!(physical.cause.as_deref(), Some("no force closure"));
        assert!(!physical.pick && !physical.place);
    }

    // A thin-end grasp that the hand holds and lifts fails both criteria at the place: the
    // fingers meet the fixture.
    let thin: Vec<&GraspRecord> = labels
        .invalid
        .iter()
        .filter(|g| g.pose.position[0] < THICK_PART_X)
        .collect();
    let at_the_place: Vec<_> = judged(&thin, 0.5)
        .into_iter()
        .filter(|(_, g, p)| g.pick && p.pick)
        .collect();
    assert!(!at_the_place.is_empty(), "no thin-end grasp is picked");
    for (grasp, geometric, physical) in &at_the_place {
        let place = Some(Step::Robot(PickPlaceStep::Place));
        assert!(
            geometric.failed == place && physical.failed == place,
            "{grasp:?}: {geometric:?}"
        );
        assert_eq!(geometric, physical);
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
    let labels = LabelOutput::at(&out_dir(&cache, &dag, "peg/label"))
        .labels()
        .unwrap();
    assert!(!labels.valid.is_empty(), "{:?}", labels.counts);
    for g in &labels.valid {
        assert!(g.pose.position[0] >= THICK_PART_X - 1e-6, "{g:?}");
    }
    let checked = LabelOutput::at(&out_dir(&cache, &dag, "peg/label"))
        .feasibility()
        .unwrap();
    assert_eq!(checked.len(), labels.valid.len() + labels.invalid.len());
    assert!(
        checked
            .iter()
            .any(|c| c.outcome.failed_step == Some(PickPlaceStep::Place))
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
            // On a stand of its own beyond the table, far out of reach.
            "place={part_pose: {position: [1.6, 0.3, 0.151], rpy_deg: [0, -90, 0]}, obstacles: [{name: stand, size: [0.1, 0.1, 0.1], pose: {position: [1.6, 0.3, 0.05]}}], sampling: {runs: 1, grasps_per_run: 1}}",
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
