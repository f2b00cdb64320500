//! The hand-made cases the contact simulation must get right, on the paper's peg
//! (experiments/peg.yaml): a grasp across the thick part holds through every tug and the peg,
//! aligned with its hole, goes in; without friction, or with too little grip, it slips; tilted
//! 10 degrees it jams at the hole's edge. And on a light part held at its end, the standing
//! post (experiments/post.yaml): the 70 N squeeze must not let it creep in the fingers, and
//! flat pads closed on it turned from a face square it up with them.

use orchestrate::dynamics::{DynamicsSpec, Outcome, PartBody, Phase, Trial, simulate};
use orchestrate::scene::{Scene, Solid};
use parry3d_f64::math::{Matrix, Pose3, Rot3, Vector};

mod common;

struct Peg {
    solid: Solid,
    body: PartBody,
    pick: Scene,
    place: Scene,
}

fn peg() -> Peg {
    case(common::peg())
}

fn case(exp: orchestrate::stages::Experiment) -> Peg {
    let assembly = exp.assembly().unwrap().unwrap();
    let solid = assembly.part.solid().unwrap();
    Peg {
        pick: assembly.pick_scene().build(&solid).unwrap(),
        place: assembly.place_scene().build(&solid).unwrap(),
        body: PartBody::of(&solid).unwrap(),
        solid,
    }
}

/// The thick part's centre, in the object frame.
const THICK: Vector = Vector::new(0.035, 0.0, 0.0);

impl Peg {
    /// A grasp from above across the thick part of the peg lying on the table: the approach
    /// straight down, the fingers closing across the part's width (horizontal, perpendicular to
    /// its length).
    fn t_object_tcp(&self) -> Pose3 {
        let t = self.pick.t_world_object;
        let approach = Vector::new(0.0, 0.0, -1.0);
        let closing = Vector::Z.cross(t.rotation * Vector::X).normalize();
        let x = closing.cross(approach);
        let t_world_tcp = Pose3::from_parts(
            t * THICK,
            Rot3::from_mat3(&Matrix::from_cols(x, closing, approach)),
        );
        t.inverse() * t_world_tcp
    }

    fn trial(&self, t_world_tcp_place: Pose3) -> Trial<'_> {
        self.trial_with(self.t_object_tcp(), t_world_tcp_place)
    }

    fn trial_with(&self, t_object_tcp: Pose3, t_world_tcp_place: Pose3) -> Trial<'_> {
        Trial {
            part: &self.body,
            t_world_object_pick: self.pick.t_world_object,
            t_world_tcp: self.pick.t_world_object * t_object_tcp,
            opening: 0.08,
            t_world_object_place: self.place.t_world_object,
            t_world_tcp_place,
            obstacles: &self.place.obstacles,
        }
    }

    /// The trial with the place planned from the grasp.
    fn aligned(&self) -> Trial<'_> {
        self.trial(self.place.t_world_object * self.t_object_tcp())
    }

    fn run(&self, spec: &DynamicsSpec, trial: &Trial) -> Outcome {
        spec.validate().unwrap();
        simulate(spec, trial).unwrap()
    }
}

fn failed_at(outcome: &Outcome) -> Option<Phase> {
    outcome.failure.as_ref().map(|f| f.phase)
}

#[test]
fn a_grasp_across_the_thick_part_holds_through_every_tug_and_the_aligned_peg_goes_in() {
    let peg = peg();
    let outcome = peg.run(&DynamicsSpec::default(), &peg.aligned());
    assert_eq!(outcome.failure, None, "{:?}", outcome.failure);
    let (moved, turned) = outcome.placed_error.unwrap();
    assert!(moved < 0.002 && turned < 2.0, "{moved} m, {turned} deg");
    // The samples cover every phase, in order, at about 30 a second.
    let phases: Vec<Phase> = outcome.samples.iter().map(|s| s.phase).collect();
    assert!(phases.windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(phases.last(), Some(&Phase::Release));
}

#[test]
fn without_friction_the_same_grasp_slips_at_the_lift() {
    let peg = peg();
    let spec = DynamicsSpec {
        friction: Some(0.0),
        ..DynamicsSpec::default()
    };
    let outcome = peg.run(&spec, &peg.aligned());
    assert_eq!(
        failed_at(&outcome),
        Some(Phase::Lift),
        "{:?}",
        outcome.failure
    );
}

#[test]
fn a_grip_too_weak_for_the_parts_weight_slips_at_the_lift_or_the_tugs() {
    let peg = peg();
    let spec = DynamicsSpec::default();
    // Two pads hold the weight m g only while 2 mu F >= m g; held off its centre of mass
    // the part must also not pivot, and the first tug, along the approach axis, doubles the
    // load.
    let weight = peg.solid.mass_properties().volume * spec.density_kg_m3 * 9.81;
    let lifts = weight / (2.0 * spec.friction());
    for (force, phases) in [
        (0.8 * lifts, &[Phase::Lift][..]),
        (1.5 * lifts, &[Phase::Lift, Phase::Tug][..]),
    ] {
        let weak = DynamicsSpec {
            grip_force_n: force,
            ..spec.clone()
        };
        let outcome = peg.run(&weak, &peg.aligned());
        assert!(
            failed_at(&outcome).is_some_and(|p| phases.contains(&p)),
            "{force} N: {:?}",
            outcome.failure
        );
    }
}

#[test]
fn tilted_ten_degrees_the_peg_jams_at_the_holes_edge() {
    let peg = peg();
    // The arm brings the peg 10 degrees off vertical, turned about the TCP's closing axis.
    let aligned = peg.place.t_world_object * peg.t_object_tcp();
    let tilt = Pose3::from_parts(
        Vector::ZERO,
        Rot3::from_axis_angle(Vector::Y, 10f64.to_radians()),
    );
    let outcome = peg.run(&DynamicsSpec::default(), &peg.trial(aligned * tilt));
    assert_eq!(
        failed_at(&outcome),
        Some(Phase::Insert),
        "{:?}",
        outcome.failure
    );
}

/// The standing post (experiments/post.yaml) grasped from above across its faces, `under_mm`
/// under its top (the fingers clear the fixture at the place), the closing axis turned by
/// `turn_deg` about the approach axis from a face's normal.
fn post_grasp(post: &Peg, under_mm: f64, turn_deg: f64) -> Pose3 {
    let t = post.pick.t_world_object;
    let top = t.translation + Vector::new(0.0, 0.0, 0.05);
    let approach = Vector::new(0.0, 0.0, -1.0);
    let face_normal = t.rotation * Vector::Y;
    assert!(
        face_normal.z.abs() < 1e-6,
        "the post stands: {face_normal:?}"
    );
    let closing = Rot3::from_axis_angle(Vector::Z, turn_deg.to_radians()) * face_normal;
    let t_world_tcp = Pose3::from_parts(
        top - Vector::new(0.0, 0.0, under_mm * 1e-3),
        Rot3::from_mat3(&Matrix::from_cols(
            closing.cross(approach),
            closing,
            approach,
        )),
    );
    t.inverse() * t_world_tcp
}

/// The trial of a grasp with its place planned from it, as the policy plans.
fn planned(post: &Peg, t_object_tcp: Pose3) -> Trial<'_> {
    post.trial_with(t_object_tcp, post.place.t_world_object * t_object_tcp)
}

#[test]
fn a_light_post_held_near_its_top_does_not_creep_in_the_fingers_and_goes_in() {
    let post = case(common::experiment("experiments/post.yaml"));
    for under_mm in [6.0, 10.0, 14.0, 18.0, 22.0, 26.0] {
        let trial = planned(&post, post_grasp(&post, under_mm, 0.0));
        let outcome = post.run(&DynamicsSpec::default(), &trial);
        assert_eq!(
            outcome.failure, None,
            "{under_mm} mm: {:?}",
            outcome.failure
        );
        let (moved, turned) = outcome.placed_error.unwrap();
        assert!(
            moved < 0.002 && turned < 2.0,
            "{under_mm} mm: {moved} m, {turned} deg"
        );
    }
}

/// Flat pads square a square part up: closed on the post turned by a few degrees from a face,
/// they meet two of its edges, and the squeeze turns it until its faces lie flush with them, so
/// the part is carried turned by the grasp's error (the robot check and the physical criterion
/// attach it as planned). A grasp across the diagonal stays as it is.
#[test]
fn a_square_post_grasped_turned_squares_up_with_the_pads_and_is_placed_turned() {
    let post = case(common::experiment("experiments/post.yaml"));
    let in_hand = |s: &orchestrate::dynamics::Sample| s.t_world_tcp.inverse() * s.t_world_object;
    for (turn_deg, squares_up, placed) in
        [(3.0, true, true), (10.0, true, false), (45.0, false, true)]
    {
        let outcome = post.run(
            &DynamicsSpec::default(),
            &planned(&post, post_grasp(&post, 14.0, turn_deg)),
        );
        let before = in_hand(&outcome.samples[0]);
        let closed = outcome
            .samples
            .iter()
            .find(|s| s.phase > Phase::Close)
            .map(in_hand)
            .unwrap();
        let turned = (before.rotation.inverse() * closed.rotation)
            .to_axis_angle()
            .1
            .to_degrees();
        let expected = if squares_up { turn_deg } else { 0.0 };
        assert!(
            (turned - expected).abs() < 1.0,
            "{turn_deg} deg: turned {turned} deg in the fingers"
        );
        if placed {
            assert_eq!(
                outcome.failure, None,
                "{turn_deg} deg: {:?}",
                outcome.failure
            );
        } else {
            // Turned 10 degrees, 12.7 mm across its faces is 14.7 mm across the 14.7 mm hole.
            assert_eq!(
                failed_at(&outcome),
                Some(Phase::Insert),
                "{turn_deg} deg: {:?}",
                outcome.failure
            );
        }
    }
}
