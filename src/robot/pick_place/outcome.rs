//! The check's vocabulary: the steps of a pick and a place, what stops one, and the outcome as
//! the Task Constructor reports it and the label stage writes it.

use serde::{Deserialize, Serialize};

use crate::robot::kinematics::Joints;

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
pub(super) struct Blocked {
    pub(super) reason: Reason,
    pub(super) at_m: Option<f64>,
}

impl From<Reason> for Blocked {
    fn from(reason: Reason) -> Self {
        Blocked { reason, at_m: None }
    }
}

impl Blocked {
    pub(super) fn in_step(self, step: PickPlaceStep) -> Failure {
        Failure {
            step,
            reason: self.reason,
            at_m: self.at_m,
            opening: false,
        }
    }
}

pub(super) fn collision(body: RobotBody, obstacle: &str) -> Reason {
    Reason::Collision {
        body,
        obstacle: obstacle.to_string(),
    }
}
