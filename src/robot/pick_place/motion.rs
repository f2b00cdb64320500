//! The poses the check visits, for recordings and pictures.

use parry3d_f64::math::Pose3;

use super::{PickPlaceStep, RobotBody};
use crate::robot::kinematics::Joints;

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
    pub(super) fn at(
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
    pub(super) fn travelled_back(&mut self, mut visited: Vec<Waypoint>) {
        visited.reverse();
        self.waypoints.extend(visited);
    }
}
