//! The trials' MCAP recordings read back by the Python `mcap` package (with its protobuf
//! decoder) in the project's virtual environment, through `scripts/check-recording`: the
//! tiny peg evaluation's, an empty one, and a trial without a plan.

use std::path::Path;
use std::process::{Command, ExitCode};

use orchestrate::engine::Output;
use orchestrate::evaluate::Criterion;
use orchestrate::evaluate::Trial;
use orchestrate::grasp::gripper::Gripper;
use orchestrate::recording::{Recorder, Setup, TrialView, topic};
use orchestrate::render::camera::Intrinsics;
use orchestrate::robot::collision::Arm;
use orchestrate::robot::pick_place::{Motion, Motions};
use orchestrate::scene::{Part, PoseSpec, Primitive, Scene, Solid};
use orchestrate::stages::{EvaluationOutput, ReportOutput};
use parry3d_f64::math::Pose3;
use serde_json::Value;

mod common;
use common::TINY_EVALUATION;

/// `scripts/check-recording` on `file`: its findings, after it found no problem.
fn check(file: &Path) -> Value {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(format!("{root}/.venv/bin/python"))
        .arg(format!("{root}/scripts/check-recording"))
        .arg(file)
        .output()
        .expect("the project's .venv (scripts/setup) has mcap and mcap-protobuf-support");
    let found: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("{e}: {}", String::from_utf8_lossy(&out.stderr));
    });
    assert!(out.status.success(), "{found:#}");
    assert_eq!(found["problems"], serde_json::json!([]));
    let topics: Vec<&str> = found["topics"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let mut expected = topic::ALL.to_vec();
    expected.sort();
    assert_eq!(topics, expected);
    found
}

/// Waypoints of a placed trial with the default motions (every 1 cm): the approach's 10
/// poses, the grasp, the lift's 1, the lower's 3, the place, the hand opening, the
/// retreat's 12.
fn placed_waypoints() -> usize {
    let m = Motions::default();
    let poses = |d: f64| (d / m.step).round() as usize;
    poses(m.approach) + 1 + poses(m.lift) + poses(m.lower) + 1 + 1 + poses(m.retreat)
}

#[test]
fn the_tiny_evaluation_is_recorded_trial_by_trial_and_reads_back() {
    let (cache, reports) = (common::scratch("rec-cache"), common::scratch("rec-reports"));
    let code = common::peg_cli(&cache, &reports, &TINY_EVALUATION, "run");
    assert_eq!(code, ExitCode::SUCCESS);
    let (dag, _) = common::run_file(Path::new("experiments/peg.yaml"), &TINY_EVALUATION, &cache);
    let dir = common::out_dir(&cache, &dag, "peg/evaluate.base.tiny");
    let evaluation = EvaluationOutput::at(&dir);
    let trials = evaluation.record().unwrap().trials;

    // Published beside the tables, the same bytes as the evaluation's.
    let published = ReportOutput::at(&reports.join(common::peg_variant(&TINY_EVALUATION)))
        .recording_file("base", "tiny");
    assert_eq!(
        std::fs::read(&published).unwrap(),
        std::fs::read(evaluation.recording()).unwrap()
    );
    let found = check(&published);
    let recorded = found["trials"].as_array().unwrap();
    assert_eq!(recorded.len(), trials.len());
    for (trial, r) in trials.iter().zip(recorded) {
        let log = r["log"].as_str().unwrap();
        let start = format!("base on tiny, frame {}", trial.frame);
        assert!(log.starts_with(&start), "{log}");
        assert!(log.contains(&trial.describe()), "{log}");
        // foxglove.Log's levels: 2 info, 3 warning.
        assert_eq!(
            r["level"],
            if trial.verdict(Criterion::GEOMETRIC).place {
                2
            } else {
                3
            }
        );
        let annotations = r["counts"]["/camera/annotations"].as_u64().unwrap_or(0);
        assert_eq!(annotations, u64::from(trial.grasp.is_some()));
        let waypoints = r["waypoints"].as_u64().unwrap() as usize;
        if trial.verdict(Criterion::GEOMETRIC).place {
            assert_eq!(waypoints, placed_waypoints(), "{r}");
        } else {
            assert!(waypoints < placed_waypoints(), "{r}");
        }
    }
    // One transform message at each trial's start and one per waypoint.
    let counts = &found["counts"];
    let waypoints: u64 = recorded
        .iter()
        .map(|r| r["waypoints"].as_u64().unwrap())
        .sum();
    assert_eq!(
        counts["/tf"].as_u64().unwrap(),
        trials.len() as u64 + waypoints
    );
    assert_eq!(
        counts["/camera/depth"].as_u64().unwrap(),
        trials.len() as u64
    );

    // A no-op run leaves the published copy alone; one edited in place is copied again.
    let modified = || std::fs::metadata(&published).unwrap().modified().unwrap();
    let before = modified();
    let code = common::peg_cli(&cache, &reports, &TINY_EVALUATION, "run");
    assert_eq!(code, ExitCode::SUCCESS);
    assert_eq!(modified(), before);
    let stored = std::fs::read(evaluation.recording()).unwrap();
    std::fs::write(&published, vec![0u8; stored.len()]).unwrap();
    let code = common::peg_cli(&cache, &reports, &TINY_EVALUATION, "run");
    assert_eq!(code, ExitCode::SUCCESS);
    assert_eq!(std::fs::read(&published).unwrap(), stored);

    // `orchestrate show` names the recording.
    let task = dag
        .graph
        .node_weights()
        .find(|t| t.label() == "peg/evaluate.base.tiny")
        .unwrap();
    let shown = Command::new(env!("CARGO_BIN_EXE_orchestrate"))
        .args([
            "--cache".as_ref(),
            cache.as_os_str(),
            "show".as_ref(),
            task.key.hex().as_ref(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&shown.stdout);
    assert!(
        stdout.contains(&format!("recording: {}", evaluation.recording().display())),
        "{stdout}"
    );
    std::fs::remove_dir_all(&cache).unwrap();
    std::fs::remove_dir_all(&reports).unwrap();
}

fn setup<'a>(k: &'a Intrinsics, solid: &'a Solid, gripper: &'a Gripper, arm: &'a Arm) -> Setup<'a> {
    let table = &Scene::new("pick", Pose3::identity(), &[])
        .unwrap()
        .obstacles[0];
    Setup {
        intrinsics: k,
        solid,
        gripper,
        arm,
        boxes: vec![table.clone()],
        source: "test on bad cases".to_string(),
    }
}

#[test]
fn an_empty_set_and_a_trial_without_a_plan_record_validly() {
    let k = Intrinsics {
        fx: 50.0,
        fy: 50.0,
        cx: 4.0,
        cy: 3.0,
        width: 8,
        height: 6,
    };
    let solid = Solid::new(&[Part {
        shape: Primitive::Box {
            size: [0.04, 0.024, 0.02],
        },
        pose: PoseSpec::default(),
    }])
    .unwrap();
    let gripper = Gripper::default();
    let arm = Arm::new(Pose3::identity(), 0.0);
    let dir = common::scratch("rec-bad-cases");
    std::fs::create_dir_all(&dir).unwrap();

    let empty = dir.join("empty.mcap");
    let recorder = Recorder::create(&empty, setup(&k, &solid, &gripper, &arm)).unwrap();
    assert_eq!(recorder.finish().unwrap(), 0);
    let found = check(&empty);
    assert_eq!(found["messages"], 0);
    assert_eq!(found["trials"], serde_json::json!([]));

    let unplanned = dir.join("unplanned.mcap");
    let trial = Trial::unplanned(7, &Criterion::all());
    let mut recorder = Recorder::create(&unplanned, setup(&k, &solid, &gripper, &arm)).unwrap();
    let depth = vec![0.7f32; 48];
    recorder
        .record(&TrialView {
            trial: &trial,
            motion: &Motion::default(),
            simulated: &[],
            depth: &depth,
            shape: [6, 8],
            t_world_camera: Pose3::identity(),
            t_world_object: Pose3::identity(),
        })
        .unwrap();
    assert_eq!(recorder.finish().unwrap(), 1);
    let found = check(&unplanned);
    let r = &found["trials"][0];
    assert_eq!(r["waypoints"], 0);
    assert!(r["counts"]["/camera/annotations"].is_null(), "{r}");
    assert_eq!(r["counts"]["/camera/depth"], 1);
    assert!(
        r["log"]
            .as_str()
            .unwrap()
            .starts_with("test on bad cases, frame 7: geometric failed at plan")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The shipped Foxglove layout shows the recordings' topics, and only those.
#[test]
fn the_layout_names_the_recordings_topics() {
    let text = std::fs::read_to_string("docs/foxglove-layout.json").unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let mut named: Vec<String> = Vec::new();
    for (id, config) in panels {
        let keys = |v: &Value| -> Vec<String> {
            v.as_object()
                .map_or_else(Vec::new, |o| o.keys().cloned().collect())
        };
        named.extend(keys(&config["topics"]));
        if id.starts_with("Image!") {
            let mode = &config["imageMode"];
            named.extend(keys(&mode["annotations"]));
            for t in ["imageTopic", "calibrationTopic"] {
                named.push(mode[t].as_str().unwrap().to_string());
            }
        }
        if let Some(t) = config["topicToRender"].as_str() {
            named.push(t.to_string());
        }
        // Panels sit in the layout tree.
        assert!(
            text.matches(&format!("\"{id}\"")).count() >= 2,
            "{id} is not laid out"
        );
    }
    for t in &named {
        assert!(
            topic::ALL.contains(&t.as_str()),
            "{t} is not a recording's topic"
        );
    }
    for t in [
        topic::DEPTH,
        topic::ANNOTATIONS,
        topic::SCENE,
        topic::POINTS,
        topic::LOG,
    ] {
        assert!(named.iter().any(|n| n == t), "the layout does not show {t}");
    }
    assert_eq!(panels["3D!orchestrate"]["followTf"], "world");
}
