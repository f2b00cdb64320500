//! `build.labels: checked`: every datapoint of the dataset, the grasp's own crop and its turned
//! copies, labelled by the evaluation's physical criterion applied to the grasp it stands for,
//! executed as the policy executes an image grasp; never by assumption. `simulated`: the
//! dynamic criterion's verdict on top.

use std::path::Path;

use orchestrate::dataset::crop::negative_offsets_deg;
use orchestrate::dataset::dexnet::read_dataset;
use orchestrate::engine::Output;
use orchestrate::evaluate::Criterion;
use orchestrate::evaluate::Evaluator;
use orchestrate::grasp::sampler::Sampler;
use orchestrate::policy::sampler::{DepthView, max_width_px};
use orchestrate::policy::{Approach, ImageGrasp, Table};
use orchestrate::scene::Scene;
use orchestrate::stages::{BuildOutput, Experiment, FramesRecord, RenderOutput};
use parry3d_f64::math::Pose3;

mod common;
use common::out_dir;

/// The peg's first frames, its datapoints checked along the camera ray (the paper's approach).
const CHECKED: [&str; 5] = [
    "finetune=null",
    "evaluate=null",
    "render.frames=3",
    "build.labels=checked",
    "render.camera=side",
];

/// A render stage's first frame as the build read it: its record, depth image and part mask.
struct Shot {
    frames: FramesRecord,
    depth: Vec<f32>,
    shape: [usize; 2],
    mask: Vec<bool>,
}

impl Shot {
    fn first(cache: &Path, dag: &orchestrate::engine::Dag, render: &str) -> Shot {
        let renders = RenderOutput::at(&out_dir(cache, dag, render));
        let frames = renders.record().unwrap();
        let index = frames.frames[0].index;
        let (depth, shape) = renders.depth(index).unwrap();
        let mask = renders.part_mask(index).unwrap();
        Shot {
            frames,
            depth,
            shape,
            mask,
        }
    }

    fn frame(&self) -> &orchestrate::stages::FrameRecord {
        &self.frames.frames[0]
    }

    fn view(&self) -> DepthView<'_> {
        let [height, width] = self.shape;
        DepthView {
            width,
            height,
            depth: &self.depth,
            mask: Some(&self.mask),
        }
    }
}

#[test]
fn checked_labels_are_the_evaluations_verdict_on_every_datapoint() {
    let cache = common::scratch("checked-labels");
    let file = Path::new("experiments/peg.yaml");
    let (dag, report) = common::run_file(file, &CHECKED, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let build_dir = out_dir(&cache, &dag, "peg/build");
    let record = BuildOutput::at(&build_dir).record().unwrap();
    let counts = record.checked.clone().expect("checked labels are counted");
    assert_eq!(counts.turned, 12 * record.grasps);
    // Turned copies that hold and place exist on the peg (a jaw turned by 15 degrees across
    // the thick part is still inside the friction cone), and the paper calls them negative.
    assert!(counts.turned_valid > 0, "{counts:?}");
    // And grasps the label stage calls valid that, executed from the image, do not hold.
    assert!(
        counts.labelled_valid_checked_valid < counts.labelled_valid,
        "{counts:?}"
    );

    // Every row of the first frame against the evaluation's own judge.
    let peg = &orchestrate::spec::load::<Experiment>(file, &[])
        .unwrap()
        .remove(0)
        .experiment;
    let feasibility = peg.feasibility().unwrap();
    let solid = peg.part.as_ref().unwrap().solid().unwrap();
    let place = feasibility.place.build(&solid).unwrap();
    let evaluator = Evaluator {
        solid: &solid,
        gripper: &peg.gripper,
        sampler: &peg.sampler,
        robot: &feasibility.robot,
        place: &place,
        dynamics: None,
    };
    let shot = Shot::first(&cache, &dag, "peg/render");
    let (frame, k, view) = (shot.frame(), shot.frames.intrinsics, shot.view());
    let t_world_object = Pose3::from(&frame.object_pose);
    let t_world_camera = Pose3::from(&frame.camera_pose);
    let pick = Scene::new("pick", t_world_object, &[]).unwrap();
    let hand = Sampler::new(
        &solid,
        solid.mass_properties().com,
        &pick,
        &peg.gripper,
        &peg.sampler,
    );
    let width_px = max_width_px(&view, &k, 0.05);
    let dataset = read_dataset(&BuildOutput::at(&build_dir).dataset(), None).unwrap();
    let angles = std::iter::once(0.0).chain(negative_offsets_deg());
    let mut turned_valid = 0;
    for (i, g) in frame.grasps.iter().enumerate() {
        for (j, offset) in angles.clone().enumerate() {
            let at = ImageGrasp::new(g.u, g.v, g.angle + f64::to_radians(offset), g.depth);
            let table = Table::under(&t_world_camera, &view, &at, width_px);
            let t_object_tcp = t_world_object.inverse()
                * t_world_camera
                * at.t_camera_grasp(&k, Approach::OpticalAxis, &table);
            let judged = evaluator.judge(t_world_object, &t_object_tcp).unwrap();
            let label = dataset.labels[13 * i + j];
            assert_eq!(
                label,
                judged.verdict(Criterion::PHYSICAL).place,
                "grasp {i}, turned {offset} deg"
            );
            // A positive holds: the hand closed there keeps the part.
            assert!(!label || hand.close(&t_object_tcp).is_ok());
            turned_valid += usize::from(label && j > 0);
        }
    }
    assert!(
        turned_valid > 0,
        "a turned copy in the first frame is valid"
    );
    let _ = std::fs::remove_dir_all(&cache);
}

/// The standing post's first frames (experiments/post.yaml: a square seen end on, the table
/// normal approach), its datapoints checked, then simulated.
fn post_labels(labels: &str, cache: &Path) -> (orchestrate::engine::Dag, Vec<bool>) {
    let file = Path::new("experiments/post.yaml");
    let sets = ["render.frames=2", labels];
    let (dag, report) = common::run_targets(file, &sets, cache, 2, &["post/build"]);
    assert!(report.ok(), "{labels}: {:?}", report.outcomes);
    let dir = out_dir(cache, &dag, "post/build");
    let dataset = read_dataset(&BuildOutput::at(&dir).dataset(), None).unwrap();
    (dag, dataset.labels)
}

#[test]
fn simulated_labels_keep_only_the_checked_positives_that_come_to_rest_at_the_place() {
    let cache = common::scratch("simulated-labels");
    let (_, checked) = post_labels("build.labels=checked", &cache);
    let (dag, simulated) = post_labels("build.labels=simulated", &cache);
    assert_eq!(checked.len(), simulated.len());
    // The simulation only takes positives away.
    assert!(checked.iter().zip(&simulated).all(|(c, s)| *c || !*s));
    let kept = simulated.iter().filter(|&&s| s).count();
    let taken = checked
        .iter()
        .zip(&simulated)
        .filter(|(c, s)| **c && !**s)
        .count();
    assert!(kept > 0, "some datapoints are placed in the simulation too");
    // The post turned 15 degrees in the pads squares up with them and is carried turned.
    assert!(taken > 0, "some checked positives are taken away");

    // The first frame's rows that differ, and as many that agree, against the evaluation's
    // dynamic judge on the grasp they stand for.
    let post = common::experiment("experiments/post.yaml");
    let solid = post.part.as_ref().unwrap().solid().unwrap();
    let place = post.feasibility().unwrap().place.build(&solid).unwrap();
    let body = orchestrate::dynamics::PartBody::of(&solid).unwrap();
    let dynamics = post.dynamics();
    let evaluator = Evaluator {
        solid: &solid,
        gripper: &post.gripper,
        sampler: &post.sampler,
        robot: &post.robot,
        place: &place,
        dynamics: Some((&dynamics, &body)),
    };
    let shot = Shot::first(&cache, &dag, "post/render");
    let (frame, k, view) = (shot.frame(), shot.frames.intrinsics, shot.view());
    let t_world_object = Pose3::from(&frame.object_pose);
    let t_world_camera = Pose3::from(&frame.camera_pose);
    let width_px = max_width_px(&view, &k, 0.08);
    let angles: Vec<f64> = std::iter::once(0.0).chain(negative_offsets_deg()).collect();
    let rows = frame.grasps.len() * angles.len();
    let differ: Vec<usize> = (0..rows).filter(|&r| checked[r] != simulated[r]).collect();
    let agree = (0..rows)
        .filter(|&r| simulated[r])
        .take(differ.len().max(1));
    let mut judged_rows = 0;
    for row in differ.iter().copied().chain(agree) {
        let (g, offset) = (
            &frame.grasps[row / angles.len()],
            angles[row % angles.len()],
        );
        let at = ImageGrasp::new(g.u, g.v, g.angle + offset.to_radians(), g.depth);
        let table = Table::under(&t_world_camera, &view, &at, width_px);
        let t_object_tcp = t_world_object.inverse()
            * t_world_camera
            * at.t_camera_grasp(&k, Approach::TableNormal, &table);
        let judged = evaluator.judge(t_world_object, &t_object_tcp).unwrap();
        assert_eq!(
            simulated[row],
            judged.verdict(Criterion::DYNAMIC).place && judged.verdict(Criterion::PHYSICAL).place,
            "row {row}, turned {offset} deg"
        );
        judged_rows += 1;
    }
    assert!(judged_rows > 0);
    let _ = std::fs::remove_dir_all(&cache);
}
