//! Which finger of the open hand hits, over many planar grasps carried from the image to the
//! part as the evaluation carries them (image grasp -> T_camera_grasp -> T_object_tcp ->
//! closing the hand). For a part symmetric under the jaw's half-turn, under a camera looking
//! straight down, the left and the right finger must hit in equal measure: a frame, sign or
//! offset error between the image grasp, the TCP and the finger boxes would tip the count.

use orchestrate::grasp::close::CloseFailure;
use orchestrate::grasp::gripper::Gripper;
use orchestrate::grasp::sampler::{Sampler, SamplerConfig};
use orchestrate::policy::{Approach, ImageGrasp, Table};
use orchestrate::render::camera::{IntrinsicsSpec, look_at};
use orchestrate::scene::{Part, PoseSpec, Primitive, Scene, Solid};
use parry3d_f64::math::{Pose3, Vector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A 40 x 24 x 20 mm box on the table at (0.5, 0), and grasps around it seen by a camera 0.7 m
/// above: (left finger hits, right finger hits, grasps).
fn finger_hits(eye: Vector, approach: Approach, grasps: usize) -> (usize, usize) {
    let solid = Solid::new(&[Part {
        shape: Primitive::Box {
            size: [0.04, 0.024, 0.02],
        },
        pose: PoseSpec::default(),
    }])
    .unwrap();
    let t_world_object = Pose3::from_translation(Vector::new(0.5, 0.0, 0.01));
    let scene = Scene::new("pick", t_world_object, &[]).unwrap();
    let (gripper, config) = (Gripper::default(), SamplerConfig::default());
    let sampler = Sampler::new(&solid, Vector::ZERO, &scene, &gripper, &config);
    let k = IntrinsicsSpec::Primesense.resolve().unwrap();
    let t_world_camera = look_at(eye, Vector::new(0.5, 0.0, 0.0)).unwrap();
    let (u0, v0, top) = k.project(t_world_camera.inverse() * Vector::new(0.5, 0.0, 0.02));
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut left, mut right) = (0, 0);
    for _ in 0..grasps {
        let g = ImageGrasp::new(
            u0 + rng.random_range(-40.0..40.0),
            v0 + rng.random_range(-40.0..40.0),
            rng.random_range(-std::f64::consts::FRAC_PI_2..std::f64::consts::FRAC_PI_2),
            top + rng.random_range(-0.01..0.03),
        );
        let table = Table {
            up: t_world_camera.rotation.inverse() * Vector::Z,
            nearest_depth: top,
        };
        let t_world_tcp = t_world_camera * g.t_camera_grasp(&k, approach, &table);
        let t_object_tcp = t_world_object.inverse() * t_world_tcp;
        if let Err(CloseFailure::OpenHandCollision { hits }) = sampler.close(&t_object_tcp) {
            left += hits.iter().filter(|h| h.hand == "left finger").count();
            right += hits.iter().filter(|h| h.hand == "right finger").count();
        }
    }
    (left, right)
}

#[test]
fn under_a_camera_looking_straight_down_both_fingers_hit_alike() {
    let above = Vector::new(0.5, 0.0, 0.7);
    for approach in [Approach::OpticalAxis, Approach::CameraRay] {
        let (left, right) = finger_hits(above, approach, 3000);
        let n = left + right;
        eprintln!("{approach:?}: {left} left, {right} right finger hits");
        assert!(
            n > 500,
            "{approach:?}: too few hits to tell ({left} left, {right} right)"
        );
        // Equal odds: left - right has mean 0 and standard deviation sqrt(n); 3.5 sigma.
        let spread = 3.5 * (n as f64).sqrt();
        assert!(
            (left as f64 - right as f64).abs() <= spread,
            "{approach:?}: {left} left against {right} right finger hits (allowed +-{spread:.0})"
        );
    }
}

/// Not a check: how lopsided a tilted camera makes the count (the peg's `side` camera), for
/// the record. Image angles fold into half a turn, so the left finger (+y, towards +u) is
/// always the one on the image's right; a tilted ray lowers one side of the hand.
#[test]
fn a_tilted_camera_ray_favours_one_finger() {
    let side = Vector::new(0.62, 0.1, 0.68);
    for approach in [Approach::OpticalAxis, Approach::CameraRay] {
        let (left, right) = finger_hits(side, approach, 3000);
        eprintln!("side camera, {approach:?}: {left} left, {right} right finger hits");
        assert!(left + right > 0);
    }
}
