//! The pick-and-place feasibility check, modelled on MoveIt Task Constructor's demo: grasp IK,
//! approach along hand z, lift along world z, then place IK, lower along world -z, open and
//! retreat along -hand z. Cartesian moves are checked every `step` with bounded joint jumps;
//! the free-space "connect" motions between them are not planned.
//!
//! The result is the part placed, or the first failing step with its reason, typed (no IK, a
//! joint jump, a colliding pair) and written as the Task Constructor reports it ("eef in
//! collision", "Collision between ...", "no IK found").

use anyhow::{Context as _, Result, bail};
use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::shape::{Shape, SharedShape};

use super::collision::{Arm, World, mounted};
use super::ik::{SHOULDER_HEIGHT, q7_samples, reach, solve};
use super::kinematics::{Joints, Q_MAX, Q_MIN, READY};
use crate::grasp::gripper::Gripper;
use crate::scene::{Obstacle, ObstacleSpec, Scene, Solid};

mod motion;
mod outcome;
mod spec;

pub use motion::{Motion, Waypoint};
use outcome::{Blocked, collision};
pub use outcome::{Failure, OutcomeRecord, PickPlaceOutcome, PickPlaceStep, Reason, RobotBody};
pub use spec::{Motions, RobotSpec};

const PART: &str = "part";
const TABLE: &str = "table";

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
        let extra: Vec<Obstacle> = spec
            .obstacles
            .iter()
            .map(ObstacleSpec::obstacle)
            .collect::<Result<_>>()
            .context("robot.obstacles")?;
        let world = |scene: &Scene, with_part: bool| {
            let mut w = World::default();
            for o in scene.obstacles.iter().chain(&extra) {
                for (t_world_piece, piece) in o.pieces() {
                    w.add(&o.name, t_world_piece, piece);
                }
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

    fn pick(&self, t_object_tcp: &Pose3, width: f64) -> Reached {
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

    fn place(&self, t_object_tcp: &Pose3, width: f64) -> Reached {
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
type Reached = std::result::Result<(Joints, Motion), (Failure, Motion)>;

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
) -> Reached {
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
