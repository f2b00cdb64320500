//! `robot:` in an experiment file: the Panda's base, the obstacles it must avoid, its IK and
//! motion settings.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::scene::{BoxSpec, PoseSpec};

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
