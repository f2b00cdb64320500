//! One grasp planned by a network on one depth frame: what the policy stage does on each of
//! its frames and the grasp service on each request, in one place, so that the same frame and
//! settings give the same plan wherever it is asked for.

use std::path::Path;

use anyhow::{Context, Result};
use parry3d_f64::math::Pose3;
use rand::SeedableRng as _;

use super::net::Gqcnn;
use super::numerics::Numerics;
use crate::dataset::crop::{DepthImage, grasp_crop};
use crate::policy::cem::{Plan, plan};
use crate::policy::sampler::{self, DepthView};
use crate::policy::spec::PolicySpec;
use crate::policy::table;
use crate::policy::{Approach, ImageGrasp, Table};
use crate::render::camera::Intrinsics;
use crate::render::frames::frame_rng;

/// Candidates per forward pass when planning: on 2 cores, batches of 16-32 crops ran 25% faster
/// than one of 400 (`cargo bench --bench policy`).
pub const SCORING_BATCH: usize = 32;

/// A depth frame to plan on.
pub struct Frame<'a> {
    /// Seeds the search: with the planner's seed, the same index gives the same draws.
    pub index: u64,
    pub intrinsics: &'a Intrinsics,
    pub width: usize,
    pub height: usize,
    /// Row-major depths (m) along the optical axis; 0 or NaN where the sensor saw nothing
    /// (filled before planning, `policy::holes`).
    pub depth: &'a [f32],
    /// The part's pixels; none keeps every pixel.
    pub mask: Option<&'a [bool]>,
    /// Where the camera is: the table's normal, for the table-normal approach and for what
    /// stands on the table; without it the table is fitted to the image.
    pub t_world_camera: Option<Pose3>,
}

/// A network loaded once with the policy's settings.
pub struct Planner {
    net: Gqcnn,
    /// The square (image px) the network's training crops were cut at.
    crop_size: usize,
    policy: PolicySpec,
    seed: u64,
}

impl Planner {
    pub fn load(
        model: &Path,
        numerics: &Numerics,
        crop_size: usize,
        policy: PolicySpec,
        seed: u64,
    ) -> Result<Planner> {
        let (mut net, _) =
            Gqcnn::load(model).with_context(|| format!("model {}", model.display()))?;
        net.set_numerics(numerics);
        Ok(Planner {
            net,
            crop_size,
            policy,
            seed,
        })
    }

    pub fn policy(&self) -> &PolicySpec {
        &self.policy
    }

    pub fn crop_size(&self) -> usize {
        self.crop_size
    }

    /// The best grasp the search finds on `frame` and T_camera_grasp by the policy's approach;
    /// none when the image offers no antipodal grasp.
    pub fn plan(&mut self, frame: &Frame) -> Result<Option<(Plan, Pose3)>> {
        let filled = crate::policy::holes::fill(frame.depth, frame.width, frame.height);
        let depth = filled.as_deref().unwrap_or(frame.depth);
        let mut view = DepthView {
            width: frame.width,
            height: frame.height,
            depth,
            mask: frame.mask,
        };
        // The table from the camera's pose; fitted to the image only where it is needed: to
        // find what stands on it, or to approach down its normal.
        let unmasked = self.policy.objects.is_some() && frame.mask.is_none();
        let table_normal = self.policy.approach == Approach::TableNormal;
        let table = match frame.t_world_camera.as_ref() {
            Some(t) => Some(table::Plane::from_pose(t)),
            None if unmasked || table_normal => table::fit(&view, frame.intrinsics),
            None => None,
        };
        let objects = match (&self.policy.objects, frame.mask, table) {
            (Some(spec), None, Some(plane)) => {
                Some(table::standing_on(&view, frame.intrinsics, &plane, spec))
            }
            _ => None,
        };
        if let Some(o) = &objects {
            view.mask = Some(o);
        }
        let image = DepthImage {
            width: frame.width,
            height: frame.height,
            depth,
        };
        let (net, crop_size) = (&self.net, self.crop_size);
        let mut quality = |grasps: &[ImageGrasp]| -> Result<Vec<f32>> {
            let crops: Vec<f32> = grasps
                .iter()
                .flat_map(|g| grasp_crop(&image, g.u, g.v, g.angle, crop_size))
                .collect();
            let depths: Vec<f32> = grasps.iter().map(|g| g.depth as f32).collect();
            Ok(net.predict(&crops, &depths, SCORING_BATCH))
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(rand::Rng::random(&mut frame_rng(
            &format!("policy/{}", self.seed),
            frame.index,
        )));
        let table_up = table.map(|p| p.up);
        let Some(plan) = plan(
            &view,
            frame.intrinsics,
            &self.policy,
            table_up,
            &mut rng,
            &mut quality,
        )?
        else {
            return Ok(None);
        };
        let up = match (table, table_normal) {
            (Some(plane), _) => plane.up,
            (None, true) => anyhow::bail!(
                "the table-normal approach needs the table's normal: the frame has no camera pose \
                 and no plane could be fitted to it (too little of the image lies on one)"
            ),
            // The other approaches do not read the table.
            (None, false) => table::FACING_THE_CAMERA,
        };
        let width_px = self.jaw_px(&view, frame.intrinsics);
        let table = Table::on(up, &view, &plan.grasp, width_px);
        let t_camera_grasp =
            plan.grasp
                .t_camera_grasp(frame.intrinsics, self.policy.approach, &table);
        Ok(Some((plan, t_camera_grasp)))
    }

    /// The gripper's opening in pixels on this view, as the sampler measures it.
    pub fn jaw_px(&self, view: &DepthView, k: &Intrinsics) -> f64 {
        sampler::max_width_px(view, k, self.policy.sampler.gripper_width_m)
    }
}
