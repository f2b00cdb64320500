//! Contact dynamics of one trial: the pick, the carry and the insertion simulated with rapier
//! (rigid bodies, contacts, Coulomb friction).
//!
//! The two Panda fingers are bodies on prismatic joints in a hand that follows the planned TCP
//! path (a kinematic body); a joint motor closes each finger at the hand's speed with at most
//! the grip force. The part is a body of its own shape, mass and inertia (from its model at a
//! density); the table, the fixture and the parts placed before are fixed. The protocol, each
//! phase a failure of its own ([`Phase`]): close and settle; lift 10 cm and hold 1 s; five tugs
//! of 0.5 s at the part's weight (GraspDataGen's: along the approach axis and four tilted from
//! it, in the grasp frame); carry to above the place pose at the arm's speed; lower into the
//! place pose; open and withdraw. Success: the part at rest within a position and angle
//! tolerance of its place pose.
//!
//! One trial steps on one thread, so its bits depend on its inputs alone.

mod path;
mod world;

use anyhow::{Result, bail};
use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::SharedShape;
use serde::{Deserialize, Serialize};

use crate::grasp::gripper::MAX_OPENING;
use crate::robot::kinematics;
use crate::scene::{Obstacle, Solid};
use crate::spec::invalid::{Checked, Invalid, positive, within};

use path::TcpPath;
use world::{Sim, World};

/// The Franka hand's continuous grasping force (N); it peaks at 140 N.
pub const HAND_FORCE_N: f64 = 70.0;

/// `evaluate.dynamics`: the physics a trial is simulated with.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// Coulomb friction between every pair of bodies (the fingers' pads, the part, the table,
    /// the fixture) [default: the task's, `sampler.friction`].
    #[serde(default)]
    pub friction: Option<f64>,
    /// The part's density (kg/m^3); printed PLA by default.
    #[serde(default = "default_density")]
    pub density_kg_m3: f64,
    /// Each finger's closing force (N), at most the hand's 70 N.
    #[serde(default = "default_grip_force")]
    pub grip_force_n: f64,
    /// How close to its place pose the part must come to rest.
    #[serde(default)]
    pub tolerance: PlaceTolerance,
    /// The arm's Cartesian speed for the carry (m/s).
    #[serde(default = "default_speed")]
    pub carry_speed_m_s: f64,
    /// Simulation steps per second.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

/// Within what the part must rest at its place pose.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlaceTolerance {
    /// How far from its place pose the part may come to rest (m); also how far it may slip
    /// in the fingers while carried.
    #[serde(default = "default_position_m")]
    pub position_m: f64,
    /// How far turned from it (degrees).
    #[serde(default = "default_angle_deg")]
    pub angle_deg: f64,
}

/// The friction where neither the experiment nor the task says one: the sampler's default.
const DEFAULT_FRICTION: f64 = 0.5;
fn default_density() -> f64 {
    1240.0
}
fn default_grip_force() -> f64 {
    HAND_FORCE_N
}
fn default_speed() -> f64 {
    0.25
}
fn default_rate() -> f64 {
    240.0
}
fn default_position_m() -> f64 {
    0.005
}
fn default_angle_deg() -> f64 {
    5.0
}

impl Default for PlaceTolerance {
    fn default() -> Self {
        PlaceTolerance {
            position_m: default_position_m(),
            angle_deg: default_angle_deg(),
        }
    }
}

impl Default for DynamicsSpec {
    fn default() -> Self {
        DynamicsSpec {
            friction: None,
            density_kg_m3: default_density(),
            grip_force_n: default_grip_force(),
            tolerance: PlaceTolerance::default(),
            carry_speed_m_s: default_speed(),
            rate_hz: default_rate(),
        }
    }
}

impl DynamicsSpec {
    pub fn friction(&self) -> f64 {
        self.friction.unwrap_or(DEFAULT_FRICTION)
    }

    /// The spec with the task's friction where it gives none.
    pub fn with_task_friction(&self, friction: f64) -> DynamicsSpec {
        DynamicsSpec {
            friction: Some(self.friction.unwrap_or(friction)),
            ..self.clone()
        }
    }

    pub fn validate(&self) -> Checked {
        if let Some(f) = self.friction {
            within("friction", f, 0.0, 10.0)?;
        }
        positive("density_kg_m3", self.density_kg_m3)?;
        if !(self.grip_force_n > 0.0 && self.grip_force_n <= HAND_FORCE_N) {
            return Err(Invalid::new(
                "grip_force_n",
                format!(
                    "must be in (0, {HAND_FORCE_N}] N, the Franka hand's continuous grasping \
                     force, got {}",
                    self.grip_force_n
                ),
            ));
        }
        positive("tolerance.position_m", self.tolerance.position_m)?;
        within("tolerance.angle_deg", self.tolerance.angle_deg, 0.0, 180.0)?;
        within("carry_speed_m_s", self.carry_speed_m_s, 0.01, 2.0)?;
        within("rate_hz", self.rate_hz, 60.0, 2000.0)
    }
}

/// The phases of the protocol, in order; a failed trial names the first that failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The fingers close on the part lying on the table, and settle.
    Close,
    /// 10 cm up, then held still for a second.
    Lift,
    /// Pulled at its weight for 0.5 s along each of five directions.
    Tug,
    /// Along the arm's path to above its place pose.
    Carry,
    /// Lowered into its place pose.
    Insert,
    /// The fingers open and the hand withdraws; the part must come to rest at its place.
    Release,
}

impl Phase {
    /// Phases up to the tugs pick the part; the rest place it.
    pub fn is_pick(self) -> bool {
        self <= Phase::Tug
    }
}

/// A trial's failure: its phase, its cause without numbers (for counting alike ones) and the
/// reason with them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub phase: Phase,
    pub cause: String,
    pub reason: String,
}

/// Where each body was at one instant: the part, the hand (at its TCP) and the fingers.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub phase: Phase,
    pub t_world_object: Pose3,
    pub t_world_tcp: Pose3,
    /// Each finger's pad centre, left (+y of the grasp frame) then right.
    pub t_world_fingers: [Pose3; 2],
}

/// A simulated trial: its failure (none: placed) and the bodies over time.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub failure: Option<Failure>,
    /// How far the part came to rest from its place pose (m, degrees), when it was carried
    /// there.
    pub placed_error: Option<(f64, f64)>,
    pub samples: Vec<Sample>,
}

/// A part as the simulation holds it, made once for all its trials: its collision shapes (its
/// primitives as they are, a mesh as its convex decomposition, since a triangle mesh has no
/// inside for a moving body to be pushed out of), and what scales a density over pieces that
/// may overlap (a union's parts count their overlap twice) to the union's mass.
pub struct PartBody {
    shapes: Vec<(Pose3, SharedShape)>,
    density_scale: f64,
}

impl PartBody {
    pub fn of(solid: &Solid) -> Result<PartBody> {
        let shapes: Vec<(Pose3, SharedShape)> = solid
            .shapes()
            .iter()
            .map(|(t, shape)| match shape.as_trimesh() {
                Some(mesh) => (
                    *t,
                    SharedShape::convex_decomposition(mesh.vertices(), mesh.indices()),
                ),
                None => (*t, shape.clone()),
            })
            .collect();
        let pieces_volume: f64 = shapes
            .iter()
            .map(|(_, s)| s.mass_properties(1.0).mass())
            .sum();
        let volume = solid.mass_properties().volume;
        if !(pieces_volume > 0.0 && volume > 0.0) {
            bail!("the part has no volume to simulate");
        }
        Ok(PartBody {
            shapes,
            density_scale: volume / pieces_volume,
        })
    }
}

/// One trial's setup: the part on the table, the grasp, and the place among its obstacles.
pub struct Trial<'a> {
    pub part: &'a PartBody,
    pub t_world_object_pick: Pose3,
    /// The grasp: TCP pose at the pick, and how far the fingers open before closing (m).
    pub t_world_tcp: Pose3,
    pub opening: f64,
    pub t_world_object_place: Pose3,
    /// Where the arm takes the TCP to place it, as planned from the grasp: a part that moved in
    /// the fingers arrives off its place by as much.
    pub t_world_tcp_place: Pose3,
    /// The table, the fixture and the parts placed before.
    pub obstacles: &'a [Obstacle],
}

/// How many steps pass between two recorded samples: about 30 a second.
const SAMPLE_EVERY_S: f64 = 1.0 / 30.0;

/// The trial simulated through every phase, stopping at the first that fails.
pub fn simulate(spec: &DynamicsSpec, trial: &Trial) -> Result<Outcome> {
    let opening = trial.opening.clamp(0.0, MAX_OPENING);
    let mut sim = Sim::new(
        World::new(spec, trial, opening)?,
        spec,
        (SAMPLE_EVERY_S * spec.rate_hz).round().max(1.0) as usize,
    );
    let failure = protocol(spec, trial, &mut sim);
    let placed_error = match &failure {
        Some(f) if f.phase <= Phase::Carry => None,
        _ => Some(sim.world.place_error(&trial.t_world_object_place)),
    };
    Ok(Outcome {
        failure,
        placed_error,
        samples: sim.samples,
    })
}

/// The grasp's hold survives a phase while the part stays within the tolerance of where the
/// fingers had it after closing, and both fingers touch it.
fn slipped(sim: &Sim, t_tcp_object: &Pose3, tol: &PlaceTolerance) -> Option<String> {
    let (moved, turned) = pose_error(&sim.world.t_tcp_object(), t_tcp_object);
    if !sim.world.both_fingers_touch() {
        return Some(format!(
            "the part left the fingers ({:.1} mm, {turned:.1} deg from where they held it)",
            moved * 1e3
        ));
    }
    (moved > tol.position_m || turned > tol.angle_deg).then(|| {
        format!(
            "the part slipped {:.1} mm and {turned:.1} deg in the fingers",
            moved * 1e3
        )
    })
}

fn fail(phase: Phase, cause: &str, reason: String) -> Option<Failure> {
    Some(Failure {
        phase,
        cause: cause.to_string(),
        reason,
    })
}

/// How far the lift raises the part, and how long it is held there (s).
const LIFT_M: f64 = 0.10;
const LIFT_S: f64 = 1.0;
const HOLD_S: f64 = 1.0;
/// Each tug's length (s), and its directions in the grasp frame (z the approach axis, out of
/// the hand; y the closing axis): GraspDataGen's [0,0,1], [0,±2,1], [±2,0,1], normalised.
const TUG_S: f64 = 0.5;
const TUGS: [[f64; 3]; 5] = [
    [0.0, 0.0, 1.0],
    [0.0, 2.0, 1.0],
    [0.0, -2.0, 1.0],
    [2.0, 0.0, 1.0],
    [-2.0, 0.0, 1.0],
];
/// The time allowed to close (at 0.1 m/s, 0.4 s from wide open) and settle (s).
const CLOSE_S: f64 = 0.6;
/// Above the place pose, where the carry ends and the insertion starts: at least this high
/// (m), and higher in steps until the part is this far clear of every obstacle (m).
const ABOVE_M: f64 = 0.05;
const ABOVE_STEP_M: f64 = 0.01;
const CLEAR_M: f64 = 0.005;
const MAX_ABOVE_M: f64 = 0.5;
/// The insertion's speed (m/s).
const INSERT_SPEED: f64 = 0.05;
/// Opening, withdrawing (m) and settling after the release (s).
const OPEN_S: f64 = 0.3;
const WITHDRAW_M: f64 = 0.05;
const SETTLE_S: f64 = 0.5;

fn protocol(spec: &DynamicsSpec, trial: &Trial, sim: &mut Sim) -> Option<Failure> {
    let tol = &spec.tolerance;
    if let Some(what) = sim.world.overlaps_at_start() {
        return fail(
            Phase::Close,
            "open hand in the part",
            format!("the open hand overlaps {what} before closing"),
        );
    }
    // Close.
    sim.world.close(spec.grip_force_n);
    sim.hold(Phase::Close, CLOSE_S);
    if !sim.world.both_fingers_touch() {
        return fail(
            Phase::Close,
            "fingers miss the part",
            format!(
                "after {CLOSE_S} s of closing the fingers are {:.1} mm apart and do not both \
                 touch the part",
                sim.world.finger_gap() * 1e3
            ),
        );
    }
    let t_tcp_object = sim.world.t_tcp_object();
    // Lift and hold.
    let lifted = raised(LIFT_M) * trial.t_world_tcp;
    sim.follow(
        Phase::Lift,
        &TcpPath::new(trial.t_world_tcp, lifted, LIFT_S),
    );
    sim.hold(Phase::Lift, HOLD_S);
    if let Some(why) = slipped(sim, &t_tcp_object, tol) {
        return fail(Phase::Lift, "slipped at the lift", why);
    }
    // Tugs at the part's weight, in the grasp frame.
    let weight = sim.world.part_mass() * world::GRAVITY;
    for (i, d) in TUGS.iter().enumerate() {
        let dir = (lifted.rotation * Vector::from(*d)).normalize();
        sim.world.set_tug(dir * weight);
        sim.hold(Phase::Tug, TUG_S);
        sim.world.set_tug(Vector::ZERO);
        if let Some(why) = slipped(sim, &t_tcp_object, tol) {
            return fail(
                Phase::Tug,
                "slipped in a tug",
                format!(
                    "tug {} of 5 (along {:?} in the grasp frame): {why}",
                    i + 1,
                    d
                ),
            );
        }
    }
    // Carry: up to a height at which the part clears the fixture, across to above its place
    // (turning on the way), then down to above the place.
    let t_world_tcp_place = trial.t_world_tcp_place;
    let above = raised(clear_height(trial)) * t_world_tcp_place;
    let here = sim.world.t_world_tcp();
    let travel_z = here.translation.z.max(above.translation.z);
    let up = raised(travel_z - here.translation.z) * here;
    let across = raised(travel_z - above.translation.z) * above;
    for (from, to) in [(here, up), (up, across), (across, above)] {
        sim.follow(
            Phase::Carry,
            &TcpPath::at_speed(from, to, spec.carry_speed_m_s),
        );
    }
    if let Some(why) = slipped(sim, &t_tcp_object, tol) {
        return fail(Phase::Carry, "slipped in the carry", why);
    }
    // Insert: lowered to the place pose; a part that meets an edge on the way slips up in the
    // fingers, or is pushed aside.
    sim.follow(
        Phase::Insert,
        &TcpPath::at_speed(above, t_world_tcp_place, INSERT_SPEED),
    );
    sim.hold(Phase::Insert, 0.2);
    let (moved, turned) = sim.world.place_error(&trial.t_world_object_place);
    if moved > tol.position_m || turned > tol.angle_deg {
        return fail(
            Phase::Insert,
            "jammed at the insertion",
            format!(
                "lowered to its place, the part stopped {:.1} mm and {turned:.1} deg from it",
                moved * 1e3
            ),
        );
    }
    // Release: open, withdraw, settle.
    sim.world.open();
    sim.hold(Phase::Release, OPEN_S);
    let withdrawn = raised(WITHDRAW_M) * t_world_tcp_place;
    sim.follow(
        Phase::Release,
        &TcpPath::at_speed(t_world_tcp_place, withdrawn, INSERT_SPEED * 2.0),
    );
    sim.hold(Phase::Release, SETTLE_S);
    let (moved, turned) = sim.world.place_error(&trial.t_world_object_place);
    (moved > tol.position_m || turned > tol.angle_deg).then(|| Failure {
        phase: Phase::Release,
        cause: "moved after the release".to_string(),
        reason: format!(
            "released, the part came to rest {:.1} mm and {turned:.1} deg from its place",
            moved * 1e3
        ),
    })
}

fn raised(dz: f64) -> Pose3 {
    Pose3::from_translation(Vector::new(0.0, 0.0, dz))
}

/// How high above its place pose the part is clear of the obstacles, so that the carry does
/// not sweep it through the fixture it is inserted into.
fn clear_height(trial: &Trial) -> f64 {
    let pieces: Vec<_> = trial.obstacles.iter().flat_map(|o| o.pieces()).collect();
    let clear_at = |h: f64| {
        let t_world_object = raised(h) * trial.t_world_object_place;
        trial.part.shapes.iter().all(|(t, shape)| {
            let t_world_shape = t_world_object * *t;
            pieces.iter().all(|(tp, piece)| {
                query::distance(&t_world_shape, shape.as_ref(), tp, piece.as_ref())
                    .is_ok_and(|d| d.distance > CLEAR_M)
            })
        })
    };
    (0..)
        .map(|i| ABOVE_M + ABOVE_STEP_M * i as f64)
        .take_while(|h| *h < MAX_ABOVE_M)
        .find(|h| clear_at(*h))
        .unwrap_or(MAX_ABOVE_M)
}

/// How far pose `b` is from `a`: the distance between their origins (m) and the angle of the
/// rotation between them (degrees).
pub fn pose_error(a: &Pose3, b: &Pose3) -> (f64, f64) {
    let (moved, turned) = kinematics::pose_error(a, b);
    (moved, turned.to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impossible_physics_is_refused_at_its_key() {
        let bad = |f: fn(&mut DynamicsSpec)| {
            let mut s = DynamicsSpec::default();
            f(&mut s);
            s.validate().unwrap_err().path
        };
        assert!(DynamicsSpec::default().validate().is_ok());
        assert_eq!(bad(|s| s.friction = Some(-0.1)), "friction");
        assert_eq!(bad(|s| s.density_kg_m3 = -1.0), "density_kg_m3");
        assert_eq!(bad(|s| s.grip_force_n = 140.0), "grip_force_n");
        assert_eq!(
            bad(|s| s.tolerance.position_m = 0.0),
            "tolerance.position_m"
        );
    }

    #[test]
    fn pose_errors_are_a_distance_and_the_smaller_angle() {
        use parry3d_f64::math::Rot3;
        let a = Pose3::IDENTITY;
        let b = Pose3::from_parts(
            Vector::new(0.003, 0.004, 0.0),
            Rot3::from_rotation_z(-30f64.to_radians()),
        );
        let (d, deg) = pose_error(&a, &b);
        assert!(
            (d - 0.005).abs() < 1e-12 && (deg - 30.0).abs() < 1e-9,
            "{d} {deg}"
        );
    }
}
