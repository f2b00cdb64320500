//! The answer to a grasp request: the grasp in the camera frame (and the world's, given the
//! camera's pose) with the fields of gqcnn's grasp planning service (`pose`, `q_value`,
//! `center_px`, `angle`, `depth`), so that a client written for that service ports easily.

use parry3d_f64::math::{Pose3, Vector};
use serde::{Deserialize, Serialize};

use super::Settings;
use crate::policy::cem::Plan;

/// A pose as ROS's `geometry_msgs/Pose` writes it in JSON.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RosPose {
    pub position: Point,
    pub orientation: Quaternion,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl From<&Pose3> for RosPose {
    fn from(p: &Pose3) -> Self {
        let (t, q) = (p.translation, p.rotation);
        RosPose {
            position: Point {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        }
    }
}

/// A TCP pose with its axes spelt out: z is the approach, y the jaw axis (the line the
/// fingers close along).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placed {
    pub pose: RosPose,
    pub approach_axis: [f64; 3],
    pub jaw_axis: [f64; 3],
}

impl From<&Pose3> for Placed {
    fn from(t: &Pose3) -> Self {
        Placed {
            pose: RosPose::from(t),
            approach_axis: (t.rotation * Vector::Z).to_array(),
            jaw_axis: (t.rotation * Vector::Y).to_array(),
        }
    }
}

/// The planned grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// T_camera_tcp (OpenCV's camera frame: x right, y down, z along the optical axis).
    pub pose: RosPose,
    pub approach_axis: [f64; 3],
    pub jaw_axis: [f64; 3],
    /// The network's predicted probability that the grasp succeeds.
    pub q_value: f64,
    /// The image grasp: centre pixel [u, v], jaw angle (rad, from +u towards +v) and the TCP's
    /// depth along the optical axis (m).
    pub center_px: [f64; 2],
    pub angle: f64,
    pub depth: f64,
    /// The gripper's opening (m) and that opening in pixels at the grasp.
    pub width_m: f64,
    pub width_px: f64,
    /// T_world_tcp, when the request gave the camera's pose.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<Placed>,
}

/// What the answer was planned with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Planned {
    /// Where the settings came from: an experiment's policy stage, or a model folder.
    pub source: String,
    pub approach: crate::policy::Approach,
    pub crop_size: usize,
    pub seed: u64,
    pub frame: u64,
    /// TCP depths under the nearest surface on the jaw line that the search proposed (m).
    pub depth_offsets_m: [f64; 2],
    /// The widest jaw the search proposed (m).
    pub gripper_width_m: f64,
    /// The open fingers checked against the image (`policy.hand`), if they were.
    pub hand: Option<crate::policy::hand::HandSpec>,
    /// Candidates the network scored.
    pub scored: usize,
    /// Without a mask, the grasp kept to what stands on the table (`policy.objects`): the
    /// table from the camera's pose, or fitted to the image.
    pub objects: Option<crate::policy::table::ObjectsSpec>,
    /// Candidates the hand check refused.
    pub refused_by_hand: usize,
    /// Pixels without depth (0 or NaN) filled before planning.
    pub holes_filled: usize,
}

/// Which frame an answer is for, and how many of its pixels had no depth.
pub struct Framed {
    pub index: u64,
    pub holes: usize,
}

/// `POST /grasp`'s answer and `orchestrate grasp`'s output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Answer {
    /// None when the image offers no grasp; `no_grasp` then says why.
    pub grasp: Option<Grasp>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_grasp: Option<String>,
    /// A grasp the network gives little chance (its quality below the server's threshold).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
    pub policy: Planned,
    /// Planning time on the server (s), not counting decoding.
    pub seconds: f64,
}

/// Why a frame got no grasp: the words a client shows.
pub const NO_GRASP: &str = "no antipodal grasp on the image: no pair of depth edges within the \
     gripper's opening faces each other under the friction cone (inside the mask, if one was \
     sent); check that the part is in view and the depths are in metres";

/// The warning for a grasp of quality `q` under threshold `min`, if it is below.
fn low_quality(q: f64, min: f64) -> Option<String> {
    (q < min).then(|| {
        format!(
            "the grasp's quality {q:.2e} is below {min}: the network gives it little chance \
             of holding; check that the image is of the camera and part it was trained for \
             (the depths in metres, the part in view)"
        )
    })
}

impl Answer {
    /// The answer for `planned` (a plan and T_camera_tcp, or none) under `settings`;
    /// `width_px` is the gripper's opening on the frame.
    pub fn new(
        planned: Option<(Plan, Pose3)>,
        t_world_camera: Option<&Pose3>,
        width_px: f64,
        settings: &Settings,
        frame: &Framed,
        seconds: f64,
    ) -> Answer {
        let policy = &settings.policy;
        let scored = planned.as_ref().map_or(0, |(p, _)| p.scored);
        let refused_by_hand = planned.as_ref().map_or(0, |(p, _)| p.refused_by_hand);
        let grasp = planned.map(|(plan, t_camera_tcp)| {
            let camera = Placed::from(&t_camera_tcp);
            Grasp {
                pose: camera.pose,
                approach_axis: camera.approach_axis,
                jaw_axis: camera.jaw_axis,
                q_value: f64::from(plan.quality),
                center_px: [plan.grasp.u, plan.grasp.v],
                angle: plan.grasp.angle,
                depth: plan.grasp.depth,
                width_m: policy.sampler.gripper_width_m,
                width_px,
                world: t_world_camera.map(|t| Placed::from(&(t * t_camera_tcp))),
            }
        });
        Answer {
            no_grasp: grasp.is_none().then(|| NO_GRASP.to_string()),
            warning: grasp
                .as_ref()
                .and_then(|g| low_quality(g.q_value, settings.min_quality)),
            grasp,
            policy: Planned {
                source: settings.source.clone(),
                approach: policy.approach,
                crop_size: settings.crop_size,
                seed: settings.seed,
                frame: frame.index,
                depth_offsets_m: policy.sampler.depth_offsets_m,
                gripper_width_m: policy.sampler.gripper_width_m,
                hand: policy.hand.clone(),
                objects: policy.objects.clone(),
                scored,
                refused_by_hand,
                holes_filled: frame.holes,
            },
            seconds,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grasp_below_the_threshold_is_answered_with_a_warning() {
        let warning = low_quality(8e-9, 0.05).unwrap();
        assert!(
            warning.starts_with("the grasp's quality 8.00e-9 is below 0.05"),
            "{warning}"
        );
        assert_eq!(low_quality(0.05, 0.05), None);
        assert_eq!(low_quality(0.9, 0.0), None);
    }
}
