//! A frame's datapoints labelled by executing them (`build.labels: checked` or `simulated`, and
//! `build.depths`): each grasp's own crop, its turned copies and its depth copies, turned into
//! the TCP pose the evaluation's policy would execute and judged as the evaluation judges a
//! trial; and what the checks counted.

use anyhow::{Context as _, Result};
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};

use super::crop::{DepthImage, grasp_crop, negative_offsets_deg};
use super::dexnet::Datapoint;
use crate::dynamics::{DynamicsSpec, PartBody};
use crate::evaluate::Evaluator;
use crate::grasp::gripper::Gripper;
use crate::grasp::sampler::{Sampler, SamplerConfig};
use crate::policy::sampler::{DepthView, max_width_px};
use crate::policy::{Approach, ImageGrasp, Table};
use crate::render::camera::Intrinsics;
use crate::render::frames::Grasp2d;
use crate::robot::pick_place::RobotSpec;
use crate::scene::{Scene, Solid};

/// Checked labels beside the label stage's: of the grasps it labelled valid, how many hold and
/// place as the policy executes them; of those it labelled invalid, how many do; and how many
/// turned copies do.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CheckedCounts {
    pub labelled_valid: usize,
    pub labelled_valid_checked_valid: usize,
    pub labelled_invalid: usize,
    pub labelled_invalid_checked_valid: usize,
    pub turned: usize,
    pub turned_valid: usize,
    /// Whether each also had to come to rest at its place in the simulation (`simulated`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub simulated: bool,
}

impl CheckedCounts {
    pub fn add(&mut self, o: &CheckedCounts) {
        self.labelled_valid += o.labelled_valid;
        self.labelled_valid_checked_valid += o.labelled_valid_checked_valid;
        self.labelled_invalid += o.labelled_invalid;
        self.labelled_invalid_checked_valid += o.labelled_invalid_checked_valid;
        self.turned += o.turned;
        self.turned_valid += o.turned_valid;
    }
}

/// The depth datapoints: how many, how many the hand holds, how many of those leave the hand
/// clear of the place scene, how many are labelled valid.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DepthCounts {
    pub datapoints: usize,
    pub held: usize,
    pub held_and_placeable: usize,
    pub positives: usize,
}

impl DepthCounts {
    pub fn add(&mut self, o: &DepthCounts) {
        self.datapoints += o.datapoints;
        self.held += o.held;
        self.held_and_placeable += o.held_and_placeable;
        self.positives += o.positives;
    }
}

/// What executing a frame's datapoints needs, made once per dataset: the part and its place
/// scene, the hand and the friction it holds with, how the policy turns an image grasp into a
/// TCP pose, and for executed labels the robot (and, simulated, the dynamic criterion's
/// physics with the part's simulation body).
pub struct Checks<'a> {
    pub solid: Solid,
    /// Where the part goes next: a grasp that holds but puts the hand into a fixture there
    /// does not serve the task at that depth.
    pub place: Scene,
    pub gripper: &'a Gripper,
    pub sampler: &'a SamplerConfig,
    pub approach: Approach,
    /// The policy's widest jaw (m), which sets the jaw line the nearest surface is taken on.
    pub gripper_width_m: f64,
    /// Each labelled grasp once more at each TCP offset under the nearest surface (m).
    pub offsets_m: &'a [f64],
    /// Set exactly when the labels are executed.
    pub robot: Option<&'a RobotSpec>,
    /// Set exactly when the labels are simulated.
    pub dynamics: Option<(&'a DynamicsSpec, PartBody)>,
}

/// A rendered frame as its datapoints are cut from it.
pub struct FrameImage<'a> {
    pub index: u64,
    pub width: usize,
    pub height: usize,
    pub depth: &'a [f32],
    /// Which pixels show the part; read only where datapoints are executed (empty otherwise).
    pub mask: &'a [bool],
    pub t_world_camera: Pose3,
    pub t_world_object: Pose3,
    pub grasps: &'a [Grasp2d],
}

/// One frame's datapoints and what its checks counted.
pub struct FrameDatapoints {
    pub points: Vec<Datapoint>,
    pub grasps: usize,
    pub depths: DepthCounts,
    pub checked: CheckedCounts,
}

/// Every datapoint of a frame: for each grasp its depth datapoints, its own crop, then its
/// turned copies (the order the dataset's bytes depend on).
pub fn frame_datapoints(
    frame: &FrameImage,
    k: &Intrinsics,
    crop_size: usize,
    checks: Option<&Checks>,
) -> Result<FrameDatapoints> {
    let image = DepthImage {
        width: frame.width,
        height: frame.height,
        depth: frame.depth,
    };
    let view = DepthView {
        width: frame.width,
        height: frame.height,
        depth: frame.depth,
        mask: Some(frame.mask),
    };
    let (t_world_camera, t_world_object) = (frame.t_world_camera, frame.t_world_object);
    let scene = Scene::new("pick", t_world_object, &[])?;
    let evaluator = checks.and_then(|c| {
        c.robot.map(|robot| Evaluator {
            solid: &c.solid,
            gripper: c.gripper,
            sampler: c.sampler,
            robot,
            place: &c.place,
            dynamics: c.dynamics.as_ref().map(|(spec, body)| (*spec, body)),
        })
    });
    let judge = match &evaluator {
        Some(e) => Some(e.on_frame(&scene).with_context(|| {
            format!("frame {}: the robot check of the part there", frame.index)
        })?),
        None => None,
    };
    let hand = checks.map(|c| {
        let com = c.solid.mass_properties().com;
        (
            c,
            Sampler::new(&c.solid, com, &scene, c.gripper, c.sampler),
            Sampler::new(&c.solid, com, &c.place, c.gripper, c.sampler),
            max_width_px(&view, k, c.gripper_width_m),
        )
    });
    // T_object_tcp of an image grasp as the policy executes it.
    let executed = |at: &ImageGrasp, table: &Table, approach: Approach| {
        t_world_object.inverse() * t_world_camera * at.t_camera_grasp(k, approach, table)
    };
    let mut out = FrameDatapoints {
        points: Vec::new(),
        grasps: 0,
        depths: DepthCounts::default(),
        checked: CheckedCounts::default(),
    };
    for g in frame.grasps {
        out.grasps += 1;
        let pose_at = |angle: f64, depth: f64| {
            [
                g.v as f32,
                g.u as f32,
                depth as f32,
                angle as f32,
                (g.v - k.cy) as f32,
                (g.u - k.cx) as f32,
                g.width_px as f32,
            ]
        };
        let datapoint = |image: Vec<f32>, angle: f64, depth: f64, valid: bool| Datapoint {
            image,
            hand_pose: pose_at(angle, depth),
            label: if valid { 1.0 } else { 0.0 },
            frame: frame.index,
            object: 0,
            pose: 0,
        };
        // With executed labels: whether the image grasp at `angle` and `depth` succeeds under
        // the evaluation's physical criterion (and, simulated, its dynamic one).
        let checked = |angle: f64, depth: f64| -> Result<Option<bool>> {
            let (Some((c, _, _, width_px)), Some(judge)) = (hand.as_ref(), judge.as_ref()) else {
                return Ok(None);
            };
            let at = ImageGrasp::new(g.u, g.v, angle, depth);
            let table = Table::under(&t_world_camera, &view, &at, *width_px);
            judge
                .holds_places_and_settles(&executed(&at, &table, c.approach))
                .map(Some)
        };
        let crop = grasp_crop(&image, g.u, g.v, g.angle, crop_size);
        if let Some((c, pick, place, width_px)) = &hand {
            let planar = ImageGrasp::new(g.u, g.v, g.angle, g.depth);
            let table = Table::under(&t_world_camera, &view, &planar, *width_px);
            for &offset in c.offsets_m {
                let at = ImageGrasp::new(g.u, g.v, g.angle, table.nearest_depth + offset);
                let t_object_tcp = executed(&at, &table, c.approach);
                let held = pick.close(&t_object_tcp).is_ok();
                let placeable = held && place.close(&t_object_tcp).is_ok();
                let valid = match &judge {
                    Some(judge) => judge.holds_places_and_settles(&t_object_tcp)?,
                    None => placeable && g.valid,
                };
                out.depths.datapoints += 1;
                out.depths.held += usize::from(held);
                out.depths.held_and_placeable += usize::from(placeable);
                out.depths.positives += usize::from(valid);
                out.points
                    .push(datapoint(crop.clone(), g.angle, at.depth, valid));
            }
        }
        let own = match checked(g.angle, g.depth)? {
            Some(valid) => {
                let c = &mut out.checked;
                if g.valid {
                    c.labelled_valid += 1;
                    c.labelled_valid_checked_valid += usize::from(valid);
                } else {
                    c.labelled_invalid += 1;
                    c.labelled_invalid_checked_valid += usize::from(valid);
                }
                valid
            }
            None => g.valid,
        };
        out.points.push(datapoint(crop, g.angle, g.depth, own));
        for offset in negative_offsets_deg() {
            let angle = g.angle + offset.to_radians();
            let valid = checked(angle, g.depth)?.inspect(|&valid| {
                out.checked.turned += 1;
                out.checked.turned_valid += usize::from(valid);
            });
            out.points.push(datapoint(
                grasp_crop(&image, g.u, g.v, angle, crop_size),
                angle,
                g.depth,
                valid.unwrap_or(false),
            ));
        }
    }
    Ok(out)
}
