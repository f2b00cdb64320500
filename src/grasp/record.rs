//! The files the sample and label stages write: JSON as in the paper (positions in metres,
//! quaternions [x, y, z, w]).

use parry3d_f64::math::{Pose3, Rot3, Vector};
use serde::{Deserialize, Serialize};

use super::sampler::{RunGrasp, SampleStats};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    pub position: [f64; 3],
    pub quaternion_xyzw: [f64; 4],
}

impl From<&Pose3> for PoseRecord {
    fn from(p: &Pose3) -> Self {
        let q = p.rotation;
        PoseRecord {
            position: p.translation.to_array(),
            quaternion_xyzw: [q.x, q.y, q.z, q.w],
        }
    }
}

impl From<&PoseRecord> for Pose3 {
    fn from(r: &PoseRecord) -> Self {
        let [x, y, z, w] = r.quaternion_xyzw;
        Pose3::from_parts(
            Vector::from(r.position),
            Rot3::from_xyzw(x, y, z, w).normalize(),
        )
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspRecord {
    /// In the frame the file names (world for sampled scenes, object for labels).
    pub pose: PoseRecord,
    pub width: f64,
    pub force_closure: bool,
    pub quality: f64,
    pub robust_quality: f64,
    /// 1 is best (highest robust quality): the role of GraspIt!'s search energy.
    pub rank: usize,
    pub run: usize,
}

/// `grasps.json` of a sample stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneGrasps {
    pub scene: String,
    /// T_world_object.
    pub object_pose: PoseRecord,
    /// Grasp poses in the world frame, best first.
    pub grasps: Vec<GraspRecord>,
    pub runs: Vec<SampleStats>,
}

impl SceneGrasps {
    /// The record of a sampled scene: grasps carried into the world, ranked in the given order.
    pub fn new(
        scene: &str,
        t_world_object: &Pose3,
        grasps: &[RunGrasp],
        runs: Vec<SampleStats>,
    ) -> Self {
        SceneGrasps {
            scene: scene.to_string(),
            object_pose: t_world_object.into(),
            grasps: grasps
                .iter()
                .enumerate()
                .map(|(i, g)| GraspRecord {
                    pose: (&(*t_world_object * g.grasp.t_object_grasp)).into(),
                    width: g.grasp.width,
                    force_closure: g.grasp.force_closure,
                    quality: g.grasp.quality,
                    robust_quality: g.grasp.robust_quality,
                    rank: i + 1,
                    run: g.run,
                })
                .collect(),
            runs,
        }
    }

    /// The grasps with their poses in the object frame.
    pub fn in_object_frame(&self) -> Vec<GraspRecord> {
        let t_object_world = Pose3::from(&self.object_pose).inverse();
        self.grasps
            .iter()
            .map(|g| GraspRecord {
                pose: (&(t_object_world * Pose3::from(&g.pose))).into(),
                ..g.clone()
            })
            .collect()
    }
}

/// `labels.json` of the label stage: pick grasps in the object frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Labels {
    pub valid: Vec<GraspRecord>,
    pub invalid: Vec<GraspRecord>,
    pub counts: LabelCounts,
    /// Under `resting: first_valid`: the stable pose the grasps were sampled in, and the more
    /// probable ones passed over. Absent otherwise, so that other labels keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resting: Option<ChosenPose>,
}

/// The stable pose `first_valid` took: the most probable that admits a valid pick grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChosenPose {
    /// Its index among the part's stable poses, most probable first.
    pub stable: usize,
    pub probability: f64,
    /// The more probable poses, each with why it admits no valid grasp.
    pub passed_over: Vec<PassedOver>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassedOver {
    pub stable: usize,
    pub probability: f64,
    pub reason: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LabelCounts {
    pub pick_sampled: usize,
    pub pick_duplicates_dropped: usize,
    pub place_sampled: usize,
    pub valid: usize,
    pub invalid: usize,
}
