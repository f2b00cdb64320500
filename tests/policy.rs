//! The policy never fails a stage on numerics: it plans 500 frames (random part poses, both
//! cameras of peg.yaml, the shipped base and a fine-tuned model, the peg and a bracket) and
//! every frame gets a plan; the mixture fallbacks it took are printed.
//!
//! The search is smaller than peg.yaml's (60 seeds, 2 rounds of 20: a quarter of the network's
//! cost, which is most of the test's time). linfa's EM rarely fails on real elites: in the runs
//! made while writing this test, neither that search nor one with every elite grasp its own
//! component nor one with covariances regularised by 1e-9 needed a fallback, so the ladder
//! itself is tested on degenerate elites in `policy::cem`, and `scripts/reproduce` reports the
//! fallbacks of peg.yaml's own 120 evaluation frames (the frame of issue 13 among them).

use std::path::Path;

use orchestrate::engine::Store;
use orchestrate::model::job::{PlansOutput, PlansRecord, TrainedOutput};

mod common;

/// Frames per (part, camera, model): 4 x 75 on the peg, 4 x 50 on the bracket.
const PEG_FRAMES: u64 = 75;
const BRACKET_FRAMES: u64 = 50;

/// 60 seeds, 2 rounds of 20.
const SEARCH: [&str; 3] = [
    "evaluate.policy.seed_samples=60",
    "evaluate.policy.iterations=2",
    "evaluate.policy.samples_per_iteration=20",
];

/// Both cameras, each with `frames` frames placed as peg.yaml's training frames are.
fn sets(frames: u64) -> String {
    let placement = "placement: {x_range: [0.42, 0.58], y_range: [-0.08, 0.08]}";
    format!(
        "evaluate.sets=[{{name: same, camera: train, frames: {frames}, first_frame: 1000, {placement}}}, \
         {{name: other, camera: side, frames: {frames}, first_frame: 2000, {placement}}}]"
    )
}

/// The plans of every policy stage instance, by label.
fn plans(cache: &Path, dag: &orchestrate::engine::Dag) -> Vec<(String, PlansRecord)> {
    let store = Store::open(cache).unwrap();
    let mut out: Vec<(String, PlansRecord)> = dag
        .graph
        .node_weights()
        .filter(|t| t.stage.kind() == "policy")
        .map(|t| {
            let record = PlansOutput::at(&store.out_dir(&t.key)).plans().unwrap();
            (t.label().to_string(), record)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn the_policy_plans_500_frames_without_a_numerical_failure() {
    let cache = common::scratch("policy-cache");
    // The peg, fine-tuned briefly on 5 frames: a network that ranks unlike the base.
    let peg_sets = sets(PEG_FRAMES);
    let mut peg_args = vec!["render.frames=5", "finetune.train.epochs=5", &peg_sets];
    peg_args.extend(SEARCH);
    let (peg, report) = common::run_file(Path::new("experiments/peg.yaml"), &peg_args, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let finetune = peg
        .graph
        .node_weights()
        .find(|t| t.stage.kind() == "finetune")
        .unwrap();
    let tuned = TrainedOutput::at(&Store::open(&cache).unwrap().out_dir(&finetune.key)).model();

    let bracket_sets = sets(BRACKET_FRAMES);
    let models = format!(
        "evaluate.models=[{{name: base, model: {{folder: models/gqcnn-2.0-base}}, crop_size: 96}}, \
         {{name: tuned, model: {{folder: {}}}, crop_size: 128}}]",
        tuned.display()
    );
    let mut bracket_args = vec![models.as_str(), &bracket_sets];
    bracket_args.extend(SEARCH);
    let (bracket, report) = common::run_file(
        Path::new("tests/fixtures/bracket.yaml"),
        &bracket_args,
        &cache,
    );
    assert!(report.ok(), "{:?}", report.outcomes);

    let all: Vec<(String, PlansRecord)> = plans(&cache, &peg)
        .into_iter()
        .chain(plans(&cache, &bracket))
        .collect();
    let frames: usize = all.iter().map(|(_, p)| p.frames.len()).sum();
    assert_eq!(frames, 500);
    let mut fallbacks = 0;
    for (label, p) in &all {
        let planned = p.frames.iter().filter(|f| f.plan.is_some()).count();
        eprintln!(
            "{label}: {planned}/{} frames planned, {} mixture fallbacks in {} frames",
            p.frames.len(),
            p.fallbacks,
            p.frames_with_fallbacks
        );
        // A frame without a plan is one whose image offers no antipodal grasp, not a failure;
        // the part is in view of both cameras in every frame, so each has one.
        assert_eq!(planned, p.frames.len(), "{label}");
        fallbacks += p.fallbacks;
    }
    eprintln!("500 frames planned; {fallbacks} mixture fits fell back");
    std::fs::remove_dir_all(&cache).unwrap();
}

#[test]
fn the_table_normal_approach_without_a_pose_goes_down_the_fitted_table() {
    use orchestrate::model::device::DeviceSetting;
    use orchestrate::model::numerics::{Mode, Numerics};
    use orchestrate::model::planner::{Frame, Planner};
    use orchestrate::policy::Approach;
    use orchestrate::policy::spec::PolicySpec;
    use orchestrate::render::camera::IntrinsicsSpec;
    use parry3d_f64::math::Vector;
    let k = IntrinsicsSpec::Primesense.resolve().unwrap();
    // A table 0.7 m away along its normal, seen by a camera tilted 15 degrees, with a block
    // 20 mm nearer at the image's centre; the table's up in the camera frame:
    let tilt = 15f64.to_radians();
    let up = Vector::new(0.0, -tilt.sin(), -tilt.cos());
    let (w, h) = (k.width as usize, k.height as usize);
    let mut depth = vec![0f32; w * h];
    for v in 0..h {
        for u in 0..w {
            let ray = Vector::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
            let block = (u as f64 - k.cx).abs() < 40.0 && (v as f64 - k.cy).abs() < 20.0;
            depth[v * w + u] = (-0.7 / up.dot(ray) - if block { 0.02 } else { 0.0 }) as f32;
        }
    }
    let policy = PolicySpec {
        approach: Approach::TableNormal,
        ..PolicySpec::franka()
    };
    let numerics = Numerics::resolve(Mode::Exact, DeviceSetting::Cpu).unwrap();
    let model = Path::new("models/gqcnn-2.0-base");
    let mut planner = Planner::load(model, &numerics, 96, policy, 1).unwrap();
    let frame = Frame {
        index: 0,
        intrinsics: &k,
        width: w,
        height: h,
        depth: &depth,
        mask: None,
        t_world_camera: None,
    };
    let (_, t_camera_grasp) = planner.plan(&frame).unwrap().expect("a grasp on the block");
    let approach = t_camera_grasp.rotation * Vector::Z;
    assert!(
        approach.dot(-up) > 1f64.to_radians().cos(),
        "approach {approach:?}, table down {:?}",
        -up
    );
}
