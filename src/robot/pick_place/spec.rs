//! `robot:` in an experiment file: the Panda's base, the obstacles it must avoid, its IK and
//! motion settings.

use serde::{Deserialize, Serialize};

use crate::scene::{ObstacleSpec, PoseSpec};
use crate::spec::invalid::{Checked, at_least, each, expect, non_negative, positive};

/// The robot in an experiment file.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// T_world_base; the base stands on the table (z >= 0).
    #[serde(default)]
    pub base: PoseSpec,
    /// Added to every link capsule's radius (m); the maker plans with 0.03.
    #[serde(default)]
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
    pub obstacles: Vec<ObstacleSpec>,
}

fn default_q7() -> usize {
    17
}
fn default_jump() -> f64 {
    0.3
}

impl RobotSpec {
    pub fn validate(&self) -> Checked {
        expect("base", self.base.position[2] >= 0.0, || {
            format!(
                "the base is {} m below the table top (z = 0): the robot would stand inside the \
                 table",
                -self.base.position[2]
            )
        })?;
        expect(
            "margin",
            self.margin.is_finite() && self.margin >= 0.0,
            || {
                format!(
                    "the safety margin must be zero or more metres, not {}",
                    self.margin
                )
            },
        )?;
        at_least("q7_samples", self.q7_samples as u64, 1)?;
        positive("max_joint_step_rad", self.max_joint_step_rad)?;
        let m = &self.motions;
        positive("motions.approach", m.approach)?;
        non_negative("motions.lift", m.lift)?;
        non_negative("motions.lower", m.lower)?;
        non_negative("motions.retreat", m.retreat)?;
        positive("motions.step", m.step)?;
        each(&self.obstacles, ObstacleSpec::validate).map_err(|e| e.within("obstacles"))
    }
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
