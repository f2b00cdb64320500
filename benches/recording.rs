//! `cargo bench --bench recording`: what a trial's MCAP recording costs beside the trial.
//!
//! The peg's 20 rendered frames (640 x 480) each take a pick grasp of the label stage, judged
//! as the evaluate stage judges a planned one (every criterion, the robot check's motion and
//! the simulation), then recorded: the depth image, calibration, point cloud, annotations, the
//! frames and the hand at every waypoint, the simulated bodies, zstd-compressed. Medians over 5 rounds of the 20 trials, per trial: the
//! judging (the reference the recording is set beside) and the recording, with the bytes.

use std::hint::black_box;
use std::io::Cursor;
use std::path::Path;
use std::time::Instant;

use orchestrate::dynamics::{DynamicsSpec, PartBody};
use orchestrate::engine::Output;
use orchestrate::evaluate::{Evaluator, Trial};
use orchestrate::policy::ImageGrasp;
use orchestrate::recording::{Recorder, Setup, TrialView};
use orchestrate::robot::collision::Arm;
use orchestrate::spec;
use orchestrate::stages::{Experiment, LabelOutput, RenderOutput};
use parry3d_f64::math::{Pose3, Vector};

#[path = "../tests/common/mod.rs"]
mod common;
use common::median;

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let cache = common::scratch("bench-recording");
    let file = Path::new("experiments/peg.yaml");
    let (dag, report) = common::run_file(file, &["finetune=null", "evaluate=null"], &cache);
    assert!(report.ok());
    let labels = LabelOutput::at(&common::out_dir(&cache, &dag, "peg/label"))
        .labels()
        .unwrap();
    let frames_dir = common::out_dir(&cache, &dag, "peg/render");
    let frames = RenderOutput::at(&frames_dir);
    let record = frames.record().unwrap();
    let depths: Vec<_> = record
        .frames
        .iter()
        .map(|f| frames.depth(f.index).unwrap())
        .collect();

    let e: Experiment = spec::load(file, &[]).unwrap().remove(0).experiment;
    let assembly = e.assembly().unwrap().unwrap();
    let solid = assembly.part.solid().unwrap();
    let place = assembly.place_scene().build(&solid).unwrap();
    let dynamics = DynamicsSpec::default().with_task_friction(e.sampler.friction);
    let part_body = PartBody::of(&solid).unwrap();
    let evaluator = Evaluator {
        solid: &solid,
        gripper: &e.gripper,
        sampler: &e.sampler,
        robot: &e.robot,
        place: &place,
        dynamics: Some((&dynamics, &part_body)),
    };
    let k = &record.intrinsics;
    let judge = |i: usize| {
        let f = &record.frames[i];
        let t_world_object = Pose3::from(&f.object_pose);
        let t_world_camera = Pose3::from(&f.camera_pose);
        let g = &labels.valid[i % labels.valid.len()];
        let t_object_tcp = Pose3::from(&g.pose);
        let judged = evaluator.judge(t_world_object, &t_object_tcp).unwrap();
        let t_world_tcp = t_world_object * t_object_tcp;
        let t_camera_tcp = t_world_camera.inverse() * t_world_tcp;
        let (u, v, depth) = k.project(t_camera_tcp.translation);
        let jaw = t_camera_tcp.transform_point(Vector::new(0.0, 0.01, 0.0));
        let (ju, jv, _) = k.project(jaw);
        let trial = Trial {
            frame: f.index,
            grasp: Some(ImageGrasp::new(u, v, (jv - v).atan2(ju - u), depth)),
            quality: Some(0.5),
            t_world_tcp: Some((&t_world_tcp).into()),
            width: Some(judged.width),
            verdicts: judged.verdicts,
        };
        (
            trial,
            judged.motion,
            judged.simulated,
            t_world_camera,
            t_world_object,
        )
    };
    let arm = Arm::new(e.robot.base.to_pose(), e.robot.margin);
    let boxes = place.obstacles.clone();
    let n = record.frames.len();
    let (mut judging, mut recording, mut bytes, mut waypoints) = (Vec::new(), Vec::new(), 0, 0);
    for _ in 0..5 {
        let start = Instant::now();
        let trials: Vec<_> = (0..n).map(|i| black_box(judge(i))).collect();
        judging.push(start.elapsed().as_secs_f64() / n as f64);
        let setup = Setup {
            intrinsics: k,
            solid: &solid,
            gripper: &e.gripper,
            arm: &arm,
            boxes: boxes.clone(),
            source: "a label-stage grasp on peg/render".to_string(),
        };
        let start = Instant::now();
        let mut out = Cursor::new(Vec::new());
        let mut recorder = Recorder::new(&mut out, setup).unwrap();
        for ((trial, motion, simulated, t_world_camera, t_world_object), (depth, shape)) in
            trials.iter().zip(&depths)
        {
            recorder
                .record(&TrialView {
                    trial,
                    motion,
                    simulated,
                    depth,
                    shape: *shape,
                    t_world_camera: *t_world_camera,
                    t_world_object: *t_world_object,
                })
                .unwrap();
        }
        recorder.finish().unwrap();
        recording.push(start.elapsed().as_secs_f64() / n as f64);
        bytes = out.get_ref().len();
        waypoints = trials.iter().map(|t| t.1.waypoints.len()).sum::<usize>();
    }
    let _ = std::fs::remove_dir_all(&cache);
    let (judging, recording) = (median(judging), median(recording));
    println!(
        "per trial over the peg's {n} frames ({}x{}, {waypoints} waypoints in all), one core: \
         judging {:.1} ms, recording {:.1} ms ({:.2}x the judging), {:.0} kB recorded",
        k.width,
        k.height,
        judging * 1e3,
        recording * 1e3,
        recording / judging,
        bytes as f64 / n as f64 / 1e3
    );
}
