//! The pick-and-place feasibility check, modelled on MoveIt Task Constructor's demo: grasp IK,
//! approach along hand z, lift along world z, then place IK, lower along world -z, open and
//! retreat along -hand z. Cartesian moves are checked every `step` with bounded joint jumps;
//! the free-space "connect" motions between them are not planned.
//!
//! The result is the part placed, or the first failing step with its reason, typed (no IK, a
//! joint jump, a colliding pair) and written as the Task Constructor reports it ("eef in
//! collision", "Collision between ...", "no IK found").

use anyhow::{Result, bail};
use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::shape::{Shape, SharedShape};
use serde::{Deserialize, Serialize};

use super::collision::{Arm, World, mounted};
use super::ik::{SHOULDER_HEIGHT, q7_samples, reach, solve};
use super::kinematics::{Joints, Q_MAX, Q_MIN, READY};
use crate::grasp::gripper::Gripper;
use crate::scene::{BoxSpec, Obstacle, PoseSpec, Scene, Solid};

const PART: &str = "part";
const TABLE: &str = "table";

/// The robot in an experiment file.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// T_world_base; the base stands on the table (z >= 0).
    #[serde(default, deserialize_with = "base_pose")]
    pub base: PoseSpec,
    /// Added to every link capsule's radius (m); the maker plans with 0.03.
    #[serde(default, deserialize_with = "margin")]
    pub margin: f64,
    /// Values of the redundant q7 tried at each IK pose.
    #[serde(default = "default_q7")]
    pub q7_samples: usize,
    /// The largest change of any joint between two steps of a Cartesian move (rad).
    #[serde(default = "default_jump")]
    pub max_joint_step_rad: f64,
    #[serde(default)]
    pub motions: Motions,
    /// Further boxes the arm must avoid in both scenes, such as the camera's body.
    #[serde(default)]
    pub obstacles: Vec<BoxSpec>,
}

fn default_q7() -> usize {
    17
}
fn default_jump() -> f64 {
    0.3
}

fn margin<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    let m = f64::deserialize(d)?;
    if !(m.is_finite() && m >= 0.0) {
        return Err(serde::de::Error::custom(format!(
            "the safety margin must be zero or more metres, not {m}"
        )));
    }
    Ok(m)
}

fn base_pose<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PoseSpec, D::Error> {
    let pose = PoseSpec::deserialize(d)?;
    if pose.position[2] < 0.0 {
        return Err(serde::de::Error::custom(format!(
            "the base is {} m below the table top (z = 0): the robot would stand inside the table",
            -pose.position[2]
        )));
    }
    Ok(pose)
}

impl Default for RobotSpec {
    fn default() -> Self {
        RobotSpec {
            base: PoseSpec::default(),
            margin: 0.0,
            q7_samples: default_q7(),
            max_joint_step_rad: default_jump(),
            motions: Motions::default(),
            obstacles: Vec::new(),
        }
    }
}

/// Cartesian distances (m); the defaults are the least the Task Constructor demo accepts.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Motions {
    pub approach: f64,
    pub lift: f64,
    pub lower: f64,
    pub retreat: f64,
    pub step: f64,
}

impl Default for Motions {
    fn default() -> Self {
        Motions {
            approach: 0.10,
            lift: 0.01,
            lower: 0.03,
            retreat: 0.12,
            step: 0.01,
        }
    }
}

/// The steps of the pick and the place, in order (the Task Constructor's stages).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PickPlaceStep {
    Grasp,
    Approach,
    Lift,
    Place,
    Lower,
    Retreat,
}

impl PickPlaceStep {
    /// Steps up to the lift pick the part; the rest place it.
    pub fn is_pick(self) -> bool {
        self <= PickPlaceStep::Lift
    }
}

/// The body of the robot in a collision.
#[derive(Clone, Debug, PartialEq)]
pub enum RobotBody {
    /// A box of the hand (a finger, the palm), by name.
    Hand(String),
    /// A link capsule of the arm, by name.
    Link(String),
    /// The part, carried in the hand.
    Part,
}

/// What stopped a step.
#[derive(Clone, Debug, PartialEq)]
pub enum Reason {
    /// No IK solution at the step's target pose.
    NoIk,
    /// Along a Cartesian move, no IK solution within `max_rad` of the previous step's joints.
    JointJump { max_rad: f64 },
    /// A body of the robot meets a body of the scene.
    Collision { body: RobotBody, obstacle: String },
}

/// The first step that failed, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    pub step: PickPlaceStep,
    pub reason: Reason,
    /// How far along the step's Cartesian move (m); none at its target pose.
    pub at_m: Option<f64>,
    /// Opening the hand at the place pose, before the retreat.
    pub opening: bool,
}

impl Failure {
    /// The colliding pair, when a collision stopped the step.
    pub fn collision(&self) -> Option<(RobotBody, String)> {
        match &self.reason {
            Reason::Collision { body, obstacle } => Some((body.clone(), obstacle.clone())),
            Reason::NoIk | Reason::JointJump { .. } => None,
        }
    }

    /// The failure without its numbers, to count alike failures by: "no IK", "joint jump",
    /// or the colliding pair ("left finger - block", "part - table").
    pub fn cause(&self) -> String {
        let what = match &self.reason {
            Reason::NoIk => "no IK".to_string(),
            Reason::JointJump { .. } => "joint jump".to_string(),
            Reason::Collision { body, obstacle } => {
                let body = match body {
                    RobotBody::Hand(name) | RobotBody::Link(name) => name.as_str(),
                    RobotBody::Part => "part",
                };
                format!("{body} - {obstacle}")
            }
        };
        if self.opening {
            format!("opening the hand: {what}")
        } else {
            what
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.opening {
            write!(f, "opening the hand: ")?;
        }
        match &self.reason {
            Reason::NoIk => write!(f, "no IK found")?,
            Reason::JointJump { max_rad } => {
                write!(f, "no IK within {max_rad} rad of the previous step")?
            }
            Reason::Collision { body, obstacle } => match body {
                RobotBody::Hand(name) => write!(f, "eef in collision: {name} - {obstacle}")?,
                RobotBody::Link(name) => write!(f, "Collision between {name} and {obstacle}")?,
                RobotBody::Part => write!(f, "Collision between part and {obstacle}")?,
            },
        }
        match self.at_m {
            Some(at) => write!(f, " at {at:.3} m"),
            None => Ok(()),
        }
    }
}

/// Whether the robot picks the part with a grasp and places it.
#[derive(Clone, Debug, PartialEq)]
pub enum PickPlaceOutcome {
    Placed {
        pick_joints: Joints,
        place_joints: Joints,
    },
    Failed {
        failure: Failure,
        /// The grasp's joints when the pick succeeded and the place failed.
        pick_joints: Option<Joints>,
    },
}

impl PickPlaceOutcome {
    pub fn is_placed(&self) -> bool {
        matches!(self, PickPlaceOutcome::Placed { .. })
    }

    pub fn failure(&self) -> Option<&Failure> {
        match self {
            PickPlaceOutcome::Placed { .. } => None,
            PickPlaceOutcome::Failed { failure, .. } => Some(failure),
        }
    }

    /// Whether the pick (grasp, approach, lift) succeeded, whatever became of the place.
    pub fn is_picked(&self) -> bool {
        self.failure().is_none_or(|f| !f.step.is_pick())
    }
}

/// An outcome as the label stage writes it (`feasibility.json`): the reason as text.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutcomeRecord {
    pub success: bool,
    /// The step that failed; written `failed_stage`, as the files have it.
    #[serde(rename = "failed_stage")]
    pub failed_step: Option<PickPlaceStep>,
    pub reason: Option<String>,
    pub pick_joints: Option<Joints>,
    pub place_joints: Option<Joints>,
}

impl From<&PickPlaceOutcome> for OutcomeRecord {
    fn from(o: &PickPlaceOutcome) -> Self {
        match o {
            PickPlaceOutcome::Placed {
                pick_joints,
                place_joints,
            } => OutcomeRecord {
                success: true,
                failed_step: None,
                reason: None,
                pick_joints: Some(*pick_joints),
                place_joints: Some(*place_joints),
            },
            PickPlaceOutcome::Failed {
                failure,
                pick_joints,
            } => OutcomeRecord {
                success: false,
                failed_step: Some(failure.step),
                reason: Some(failure.to_string()),
                pick_joints: *pick_joints,
                place_joints: None,
            },
        }
    }
}

/// Why a move or a pose is blocked, before it is known which step it was.
struct Blocked {
    reason: Reason,
    at_m: Option<f64>,
}

impl From<Reason> for Blocked {
    fn from(reason: Reason) -> Self {
        Blocked { reason, at_m: None }
    }
}

impl Blocked {
    fn in_step(self, step: PickPlaceStep) -> Failure {
        Failure {
            step,
            reason: self.reason,
            at_m: self.at_m,
            opening: false,
        }
    }
}

fn collision(body: RobotBody, obstacle: &str) -> Reason {
    Reason::Collision {
        body,
        obstacle: obstacle.to_string(),
    }
}

/// The pick-and-place check of one assembly step: the robot, the hand, the part, and both
/// scenes as collision worlds.
pub struct PickPlaceCheck {
    arm: Arm,
    gripper: Gripper,
    part: Vec<(Pose3, SharedShape)>,
    t_world_object_pick: Pose3,
    t_world_object_place: Pose3,
    /// The pick scene with the part resting in it, and without.
    pick_world: World,
    pick_world_empty: World,
    /// The place scene without the part, and with it placed (after release).
    place_world: World,
    place_world_placed: World,
    q7s: Vec<f64>,
    max_jump: f64,
    motions: Motions,
}

impl PickPlaceCheck {
    pub fn new(
        spec: &RobotSpec,
        gripper: &Gripper,
        solid: &Solid,
        pick: &Scene,
        place: &Scene,
    ) -> Result<PickPlaceCheck> {
        let t_world_base = spec.base.to_pose();
        let shoulder = t_world_base.transform_point(Vector::new(0.0, 0.0, SHOULDER_HEIGHT));
        let reach = reach();
        let (lo, hi) = solid.aabb();
        let part_radius = (hi - lo).length() / 2.0;
        for scene in [pick, place] {
            let distance = (scene.t_world_object.translation - shoulder).length();
            if distance > reach + part_radius {
                bail!(
                    "{}: the part is {distance:.3} m from the robot's shoulder; the Panda reaches \
                     about {reach:.3} m (move the part or `robot.base`)",
                    scene.name
                );
            }
        }
        let extra: Vec<Obstacle> = spec.obstacles.iter().map(BoxSpec::obstacle).collect();
        let world = |scene: &Scene, with_part: bool| {
            let mut w = World::default();
            for o in &scene.obstacles {
                w.add(&o.name, o.t_world_obstacle, SharedShape::new(o.shape));
            }
            for o in &extra {
                w.add(&o.name, o.t_world_obstacle, SharedShape::new(o.shape));
            }
            if with_part {
                for (t_object_shape, shape) in solid.shapes() {
                    w.add(PART, scene.t_world_object * *t_object_shape, shape.clone());
                }
            }
            w
        };
        let arm = Arm::new(t_world_base, spec.margin);
        let (capsules, _) = arm.posed(&READY);
        let base_world = world(pick, false);
        if let Some(hit) = capsules
            .iter()
            .filter(|(name, _, _)| mounted(name))
            .find_map(|(_, pose, shape)| base_world.hit(pose, *shape, |b| b == TABLE))
        {
            bail!("robot.base: the robot's base stands inside `{hit}`");
        }
        Ok(PickPlaceCheck {
            arm,
            gripper: gripper.clone(),
            part: solid.shapes().to_vec(),
            pick_world: world(pick, true),
            pick_world_empty: base_world,
            place_world: world(place, false),
            place_world_placed: world(place, true),
            t_world_object_pick: pick.t_world_object,
            t_world_object_place: place.t_world_object,
            q7s: q7_samples(spec.q7_samples.max(1)),
            max_jump: spec.max_joint_step_rad,
            motions: spec.motions.clone(),
        })
    }

    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// Whether the robot can pick the part with the grasp T_object_tcp (fingers closing to
    /// `width`) and place it.
    pub fn check(&self, t_object_tcp: &Pose3, width: f64) -> PickPlaceOutcome {
        self.check_with_motion(t_object_tcp, width).0
    }

    /// The check and the motion it checked, in the robot's order of travel (see [`Motion`]).
    pub fn check_with_motion(
        &self,
        t_object_tcp: &Pose3,
        width: f64,
    ) -> (PickPlaceOutcome, Motion) {
        let (pick_joints, mut motion) = match self.pick(t_object_tcp, width) {
            Ok(moved) => moved,
            Err((failure, mut motion)) => {
                motion.collision = failure.collision();
                let outcome = PickPlaceOutcome::Failed {
                    failure,
                    pick_joints: None,
                };
                return (outcome, motion);
            }
        };
        let outcome = match self.place(t_object_tcp, width) {
            Ok((place_joints, place)) => {
                motion.waypoints.extend(place.waypoints);
                PickPlaceOutcome::Placed {
                    pick_joints,
                    place_joints,
                }
            }
            Err((failure, place)) => {
                motion.waypoints.extend(place.waypoints);
                motion.hand_alone = place.hand_alone;
                motion.collision = failure.collision();
                PickPlaceOutcome::Failed {
                    failure,
                    pick_joints: Some(pick_joints),
                }
            }
        };
        (outcome, motion)
    }

    fn pick(&self, t_object_tcp: &Pose3, width: f64) -> Checked {
        use PickPlaceStep::*;
        let t_world_tcp = self.t_world_object_pick * *t_object_tcp;
        let open = self.gripper.opening;
        // The sampler already checked the open hand against the part itself.
        self.eef_free(&self.pick_world, &t_world_tcp, open, |b| b == PART)
            .map_err(|r| hand_blocked(Grasp, r, &t_world_tcp, open))?;
        let t_tcp_object = t_object_tcp.inverse();
        let resting = |_: &Pose3| self.t_world_object_pick;
        let solutions = self
            .free_solutions(&t_world_tcp, &self.pick_world)
            .map_err(|(r, q)| arm_blocked(Grasp, r, q, &t_world_tcp, open, &resting))?;
        let carried = |t: &Pose3| *t * t_tcp_object;
        first_that_moves(solutions, |q| {
            let mut motion = Motion::default();
            let approach = self.path(
                &Leg::new(Approach, q, &t_world_tcp, open, &resting),
                self.motions.approach,
                Along::HandZBack,
                |q, t| self.robot_free(&self.pick_world, q, t, open, None, |b| b == PART),
            );
            motion.travelled_back(approach.visited);
            if let Some(blocked) = approach.blocked {
                return Err((blocked.in_step(Approach), motion));
            }
            motion
                .waypoints
                .push(Waypoint::at(Grasp, q, &t_world_tcp, width, &resting));
            let lift = self.path(
                &Leg::new(Lift, q, &t_world_tcp, width, &carried),
                self.motions.lift,
                Along::WorldUp,
                |q, t| {
                    let world = &self.pick_world_empty;
                    self.robot_free(world, q, t, width, Some(&t_tcp_object), |_| false)
                },
            );
            motion.waypoints.extend(lift.visited);
            match lift.blocked {
                Some(blocked) => Err((blocked.in_step(Lift), motion)),
                None => Ok(motion),
            }
        })
    }

    fn place(&self, t_object_tcp: &Pose3, width: f64) -> Checked {
        use PickPlaceStep::*;
        let t_world_tcp = self.t_world_object_place * *t_object_tcp;
        let t_tcp_object = t_object_tcp.inverse();
        self.eef_free(&self.place_world, &t_world_tcp, width, |_| false)
            .map_err(|r| hand_blocked(Place, r, &t_world_tcp, width))?;
        let open = self.gripper.opening;
        let carried = |t: &Pose3| *t * t_tcp_object;
        let solutions = self
            .free_solutions(&t_world_tcp, &self.place_world)
            .map_err(|(r, q)| arm_blocked(Place, r, q, &t_world_tcp, width, &carried))?;
        let placed = |_: &Pose3| self.t_world_object_place;
        first_that_moves(solutions, |q| {
            let mut motion = Motion::default();
            let lower = self.path(
                &Leg::new(Lower, q, &t_world_tcp, width, &carried),
                self.motions.lower,
                Along::WorldUp,
                |q, t| {
                    let world = &self.place_world;
                    self.robot_free(world, q, t, width, Some(&t_tcp_object), |_| false)
                },
            );
            motion.travelled_back(lower.visited);
            if let Some(blocked) = lower.blocked {
                return Err((blocked.in_step(Lower), motion));
            }
            motion
                .waypoints
                .push(Waypoint::at(Place, q, &t_world_tcp, width, &carried));
            // Opening the hand at the place pose, then backing out of the placed part.
            let world = &self.place_world_placed;
            motion
                .waypoints
                .push(Waypoint::at(Retreat, q, &t_world_tcp, open, &placed));
            if let Err(r) = self.eef_free(world, &t_world_tcp, open, |_| false) {
                let failure = Failure {
                    opening: true,
                    ..Blocked::from(r).in_step(Retreat)
                };
                return Err((failure, motion));
            }
            let retreat = self.path(
                &Leg::new(Retreat, q, &t_world_tcp, open, &placed),
                self.motions.retreat,
                Along::HandZBack,
                |q, t| self.robot_free(world, q, t, open, None, |_| false),
            );
            motion.waypoints.extend(retreat.visited);
            match retreat.blocked {
                Some(blocked) => Err((blocked.in_step(Retreat), motion)),
                None => Ok(motion),
            }
        })
    }

    /// The hand alone at the target, with the fingers at `opening`.
    fn eef_free(
        &self,
        world: &World,
        t_world_tcp: &Pose3,
        opening: f64,
        skip: impl Fn(&str) -> bool,
    ) -> std::result::Result<(), Reason> {
        for b in self.gripper.boxes(opening.min(self.gripper.opening)) {
            let pose = *t_world_tcp * b.t_grasp_box;
            if let Some(hit) = world.hit(&pose, &b.shape, &skip) {
                return Err(collision(RobotBody::Hand(b.name.to_string()), hit));
            }
        }
        Ok(())
    }

    /// Collision-free IK solutions at the target over the q7 samples, nearest to `ready` first;
    /// or why there are none, with the first colliding solution.
    fn free_solutions(
        &self,
        t_world_tcp: &Pose3,
        world: &World,
    ) -> std::result::Result<Vec<Joints>, (Reason, Option<Joints>)> {
        let t_base_tcp = self.arm.t_world_base.inverse() * *t_world_tcp;
        let mut all = Vec::new();
        for &q7 in &self.q7s {
            all.extend(solve(&t_base_tcp, q7, 0.0));
        }
        if all.is_empty() {
            return Err((Reason::NoIk, None));
        }
        let mut first_collision = None;
        let mut free: Vec<Joints> = all
            .into_iter()
            .filter(|q| match self.arm_free(world, q) {
                Ok(()) => true,
                Err(r) => {
                    first_collision.get_or_insert((r, Some(*q)));
                    false
                }
            })
            .collect();
        if free.is_empty() {
            return Err(first_collision.expect("some solution collided"));
        }
        free.sort_by(|a, b| joint_distance(a, &READY).total_cmp(&joint_distance(b, &READY)));
        Ok(free)
    }

    fn arm_free(&self, world: &World, q: &Joints) -> std::result::Result<(), Reason> {
        let (capsules, _) = self.arm.posed(q);
        for (name, pose, shape) in &capsules {
            if let Some(hit) = world.hit(pose, *shape, |b| b == TABLE && mounted(name)) {
                return Err(collision(RobotBody::Link(name.to_string()), hit));
            }
        }
        Ok(())
    }

    /// Arm, hand and (when attached, given T_tcp_object) the part at `q`, whose TCP is
    /// `t_world_tcp`; `hand_skip` names bodies the hand may touch.
    fn robot_free(
        &self,
        world: &World,
        q: &Joints,
        t_world_tcp: &Pose3,
        opening: f64,
        t_tcp_object: Option<&Pose3>,
        hand_skip: impl Fn(&str) -> bool,
    ) -> std::result::Result<(), Reason> {
        self.arm_free(world, q)?;
        self.eef_free(world, t_world_tcp, opening, hand_skip)?;
        if let Some(t_tcp_object) = t_tcp_object {
            let t_world_object = *t_world_tcp * *t_tcp_object;
            for (t_object_shape, shape) in &self.part {
                let pose = t_world_object * *t_object_shape;
                if let Some(hit) = world.hit(&pose, shape.as_ref() as &dyn Shape, |_| false) {
                    return Err(collision(RobotBody::Part, hit));
                }
            }
        }
        Ok(())
    }

    /// A Cartesian move from the leg's start over `distance`, checked every `step` with IK
    /// continuity (same q7, bounded joint jumps) and `free` at each step: the poses it visited
    /// (a colliding one last) and what blocked it.
    fn path(
        &self,
        leg: &Leg,
        distance: f64,
        along: Along,
        free: impl Fn(&Joints, &Pose3) -> std::result::Result<(), Reason>,
    ) -> CartesianMove {
        let steps = (distance / self.motions.step).ceil().max(1.0) as usize;
        let direction = match along {
            Along::HandZBack => leg.start.rotation * Vector::new(0.0, 0.0, -1.0),
            Along::WorldUp => Vector::new(0.0, 0.0, 1.0),
        };
        let mut q = *leg.q_start;
        let mut visited = Vec::with_capacity(steps);
        for k in 1..=steps {
            let travelled = distance * k as f64 / steps as f64;
            let mut pose = *leg.start;
            pose.translation += direction * travelled;
            let t_base_tcp = self.arm.t_world_base.inverse() * pose;
            let Some(next) =
                nearest_solution(&t_base_tcp, &q).filter(|n| max_jump(n, &q) <= self.max_jump)
            else {
                let reason = Reason::JointJump {
                    max_rad: self.max_jump,
                };
                return CartesianMove::blocked(visited, reason, travelled);
            };
            visited.push(Waypoint::at(
                leg.step,
                &next,
                &pose,
                leg.opening,
                leg.object,
            ));
            if let Err(reason) = free(&next, &pose) {
                return CartesianMove::blocked(visited, reason, travelled);
            }
            q = next;
        }
        CartesianMove {
            visited,
            blocked: None,
        }
    }
}

/// A pick or a place: the joints it ends with and the motion, or the failure and the motion
/// up to it.
type Checked = std::result::Result<(Joints, Motion), (Failure, Motion)>;

/// The hand alone blocked at a target pose, before any IK.
fn hand_blocked(
    step: PickPlaceStep,
    reason: Reason,
    t_world_tcp: &Pose3,
    opening: f64,
) -> (Failure, Motion) {
    let motion = Motion {
        hand_alone: Some((*t_world_tcp, opening)),
        ..Motion::default()
    };
    (Blocked::from(reason).in_step(step), motion)
}

/// No IK solution at a target pose, or none free: the first colliding one is the pose shown.
fn arm_blocked(
    step: PickPlaceStep,
    reason: Reason,
    q: Option<Joints>,
    t_world_tcp: &Pose3,
    opening: f64,
    object: &dyn Fn(&Pose3) -> Pose3,
) -> (Failure, Motion) {
    let motion = Motion {
        waypoints: q
            .iter()
            .map(|q| Waypoint::at(step, q, t_world_tcp, opening, object))
            .collect(),
        ..Motion::default()
    };
    (Blocked::from(reason).in_step(step), motion)
}

/// A pose of the robot along the checked motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoint {
    pub step: PickPlaceStep,
    pub q: Joints,
    pub t_world_tcp: Pose3,
    /// How far apart the fingers are (m).
    pub opening: f64,
    /// Where the part is: resting, carried in the hand, or placed.
    pub t_world_object: Pose3,
}

impl Waypoint {
    fn at(
        step: PickPlaceStep,
        q: &Joints,
        t_world_tcp: &Pose3,
        opening: f64,
        object: &dyn Fn(&Pose3) -> Pose3,
    ) -> Waypoint {
        Waypoint {
            step,
            q: *q,
            t_world_tcp: *t_world_tcp,
            opening,
            t_world_object: object(t_world_tcp),
        }
    }
}

/// The poses the check visited, in the robot's order of travel: approach (pre-grasp to
/// grasp), grasp (the hand closed), lift, lower (from above the place pose), place, then the
/// hand opening and the retreat. A move that failed ends at the pose that stopped it: the
/// check plans the approach and the lower outwards from their IK pose, so a failed one plays
/// in that order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Motion {
    pub waypoints: Vec<Waypoint>,
    /// The robot's body and the obstacle that met where a failed motion stopped: at its last
    /// waypoint, or at `hand_alone`.
    pub collision: Option<(RobotBody, String)>,
    /// The hand checked alone at a target pose (T_world_tcp, its opening) and blocked there,
    /// before the arm had a pose to show.
    pub hand_alone: Option<(Pose3, f64)>,
}

impl Motion {
    /// Appends a move the check planned backwards from where the robot arrives.
    fn travelled_back(&mut self, mut visited: Vec<Waypoint>) {
        visited.reverse();
        self.waypoints.extend(visited);
    }
}

/// A Cartesian move's start: its step, the joints and TCP pose it starts from, the fingers'
/// opening along it, and where the part is at each of its TCP poses.
struct Leg<'a> {
    step: PickPlaceStep,
    q_start: &'a Joints,
    start: &'a Pose3,
    opening: f64,
    object: &'a dyn Fn(&Pose3) -> Pose3,
}

impl<'a> Leg<'a> {
    fn new(
        step: PickPlaceStep,
        q_start: &'a Joints,
        start: &'a Pose3,
        opening: f64,
        object: &'a dyn Fn(&Pose3) -> Pose3,
    ) -> Leg<'a> {
        Leg {
            step,
            q_start,
            start,
            opening,
            object,
        }
    }
}

/// A checked Cartesian move: the waypoints it visited, and where it was blocked if it was.
struct CartesianMove {
    visited: Vec<Waypoint>,
    blocked: Option<Blocked>,
}

impl CartesianMove {
    fn blocked(visited: Vec<Waypoint>, reason: Reason, at_m: f64) -> CartesianMove {
        CartesianMove {
            visited,
            blocked: Some(Blocked {
                reason,
                at_m: Some(at_m),
            }),
        }
    }
}

#[derive(Clone, Copy)]
enum Along {
    /// Backwards along the hand's approach axis (from the grasp to the pre-grasp).
    HandZBack,
    WorldUp,
}

/// The first IK solution from which `moves` succeeds with its motion, or the first
/// solution's failure with its motion.
fn first_that_moves(
    solutions: Vec<Joints>,
    moves: impl Fn(&Joints) -> std::result::Result<Motion, (Failure, Motion)>,
) -> Checked {
    let mut first_failure = None;
    for q in solutions {
        match moves(&q) {
            Ok(motion) => return Ok((q, motion)),
            Err(f) => {
                first_failure.get_or_insert(f);
            }
        }
    }
    Err(first_failure.expect("IK stages return at least one solution"))
}

/// Changes of q7 tried when keeping it fixed would make the other joints jump: a Cartesian
/// planner moves the redundant joint too.
const Q7_NUDGES: [f64; 6] = [-0.05, 0.05, -0.1, 0.1, -0.2, 0.2];
/// A step whose joints all move less than this needs no q7 nudge.
const SMOOTH_STEP: f64 = 0.05;

/// The IK solution at `t_base_tcp` closest to `q` (largest joint change), keeping q7 where
/// that is smooth.
fn nearest_solution(t_base_tcp: &Pose3, q: &Joints) -> Option<Joints> {
    let nearest = |q7: f64| {
        solve(t_base_tcp, q7, q[0])
            .into_iter()
            .min_by(|a, b| max_jump(a, q).total_cmp(&max_jump(b, q)))
    };
    let same = nearest(q[6]);
    if same.is_some_and(|s| max_jump(&s, q) <= SMOOTH_STEP) {
        return same;
    }
    Q7_NUDGES
        .iter()
        .map(|d| q[6] + d)
        .filter(|q7| (Q_MIN[6]..=Q_MAX[6]).contains(q7))
        .filter_map(nearest)
        .chain(same)
        .min_by(|a, b| max_jump(a, q).total_cmp(&max_jump(b, q)))
}

fn max_jump(a: &Joints, b: &Joints) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn joint_distance(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>()
}
