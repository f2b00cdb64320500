//! `build`: the Dex-Net 2.0 dataset from the rendered frames: a grasp-aligned crop per grasp
//! plus 12 turned negatives, and optionally the same grasp at other TCP depths, labelled by
//! whether the closed hand holds the part there.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use parry3d_f64::math::Pose3;

use super::render::RenderOutput;
use super::{PartParams, PartSpec, obstacle_inputs, to_params};
use crate::artifact::{DatasetFolder, Record};
use crate::dataset::crop::{DepthImage, check_crop, grasp_crop, negative_offsets_deg};
use crate::dataset::dexnet::{
    Datapoint, DatasetStats, SplitBy, TASK_LABELS, merge_task_datasets, write_dataset,
};
use crate::engine::{Context, Input, Output, Produces, Stage, Upstream};
use crate::grasp::gripper::{Gripper, TCP_DEPTH_REACH};
use crate::grasp::sampler::{Sampler, SamplerConfig};
use crate::policy::sampler::{DepthView, max_width_px};
use crate::policy::{Approach, ImageGrasp, Table};
use crate::scene::{Scene, SceneSpec};
use crate::spec::invalid::{Checked, expect};

/// The build stage's output folder: `build.json` and the dataset folder.
pub struct BuildOutput {
    dir: PathBuf,
}

impl Output for BuildOutput {
    fn at(dir: &Path) -> Self {
        BuildOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl BuildOutput {
    const RECORD: Record<BuildRecord> =
        Record::new("build.json", "a build file of the build stage");

    /// What went into the dataset.
    pub fn record(&self) -> Result<BuildRecord> {
        Self::RECORD.read(&self.dir)
    }

    pub fn dataset(&self) -> PathBuf {
        DatasetFolder::at(&self.dir)
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BuildSpec {
    /// Side of the square cropped around each grasp before resizing to 32 x 32 (px).
    #[serde(default = "default_crop")]
    pub crop_size: usize,
    #[serde(default = "default_val")]
    pub val_fraction: f64,
    /// Datapoints that teach depth; none by default (left out of the key's text then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depths: Option<DepthSpec>,
}

/// Every labelled grasp once more at each TCP offset under the nearest surface on its jaw
/// line, executed as the policy executes an image grasp (its approach), labelled valid where
/// the grasp serves the task and, at that depth, the closed hand holds the part on the table
/// and is clear of the place scene with the part in its place pose: the negatives the turned
/// crops never give, the same grasp too shallow (no hold) or too deep (the hand in the
/// fixture when placed).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DepthSpec {
    /// The offsets (m): 0 puts the TCP on the nearest surface, positive values under it.
    pub offsets_m: Vec<f64>,
}

impl BuildSpec {
    pub fn validate(&self) -> Checked {
        expect(
            "val_fraction",
            self.val_fraction > 0.0 && self.val_fraction < 1.0,
            || {
                format!(
                    "must be between 0 and 1 (both sides of the split need frames), got {}",
                    self.val_fraction
                )
            },
        )?;
        if let Some(d) = &self.depths {
            d.validate().map_err(|e| e.within("depths"))?;
        }
        Ok(())
    }
}

impl DepthSpec {
    pub fn validate(&self) -> Checked {
        expect("offsets_m", !self.offsets_m.is_empty(), || {
            "needs at least one TCP offset (m under the nearest surface)".to_string()
        })?;
        let [lo, hi] = TCP_DEPTH_REACH;
        for &offset in &self.offsets_m {
            expect("offsets_m", (lo..=hi).contains(&offset), || {
                format!(
                    "{offset} m is beyond the hand's reach: the TCP can sit {lo:.4} to {hi:.4} m \
                     under the nearest surface (the fingertips end 8.8 mm past it, the fingers \
                     are 53.8 mm long)"
                )
            })?;
        }
        Ok(())
    }
}

fn default_crop() -> usize {
    128
}

fn default_val() -> f64 {
    0.1
}

impl Default for BuildSpec {
    fn default() -> Self {
        BuildSpec {
            crop_size: default_crop(),
            val_fraction: default_val(),
            depths: None,
        }
    }
}

/// What a build stage's key covers.
#[derive(Serialize)]
struct Params<'a> {
    seed: u64,
    spec: &'a BuildSpec,
    /// Only with `depths`, so that keys without it stay.
    #[serde(skip_serializing_if = "Option::is_none")]
    hold: Option<HoldParams<'a>>,
}

#[derive(Serialize)]
struct HoldParams<'a> {
    part: PartParams<'a>,
    place: &'a SceneSpec,
    gripper: &'a Gripper,
    sampler: &'a SamplerConfig,
    approach: Approach,
    gripper_width_m: f64,
}

/// What the depth datapoints' hold check needs: the part, the place scene, the hand, the
/// friction it holds with, and how the policy turns an image grasp into a TCP pose.
#[derive(Clone, Debug)]
pub struct HoldCheck {
    pub part: PartSpec,
    /// Where the part goes next: a grasp that holds but puts the hand into a fixture there
    /// does not serve the task at that depth.
    pub place: SceneSpec,
    pub gripper: Gripper,
    pub sampler: SamplerConfig,
    pub approach: Approach,
    /// The policy's widest jaw (m), which sets the jaw line the nearest surface is taken on.
    pub gripper_width_m: f64,
}

pub struct BuildStage {
    pub seed: u64,
    pub spec: BuildSpec,
    /// The training frames it crops.
    pub frames: Upstream<RenderOutput>,
    /// Set exactly when `spec.depths` is.
    pub hold: Option<HoldCheck>,
}

/// `build.json`: what went into the dataset.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BuildRecord {
    pub frames: usize,
    pub grasps: usize,
    pub dataset: DatasetStats,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depths: Option<DepthCounts>,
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

impl Produces for BuildStage {
    type Output = BuildOutput;
}

impl Stage for BuildStage {
    fn kind(&self) -> &'static str {
        "build"
    }
    fn expected_seconds(&self) -> f64 {
        1.0
    }
    fn version(&self) -> u32 {
        // 2: obj_labels and pose_labels written.
        2
    }
    fn params(&self) -> Json {
        to_params(&Params {
            seed: self.seed,
            spec: &self.spec,
            hold: self.hold.as_ref().map(|h| HoldParams {
                part: h.part.params(),
                place: &h.place,
                gripper: &h.gripper,
                sampler: &h.sampler,
                approach: h.approach,
                gripper_width_m: h.gripper_width_m,
            }),
        })
    }
    fn inputs(&self) -> Vec<Input> {
        let mut inputs = vec![self.frames.input()];
        if let Some(h) = &self.hold {
            inputs.extend(h.part.mesh_input());
            inputs.extend(obstacle_inputs(h.place.obstacles()));
        }
        inputs
    }
    fn outputs(&self) -> Vec<String> {
        vec![BuildOutput::RECORD.declared(), DatasetFolder::declared()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let frames = ctx.read(&self.frames)?;
        let record = frames.record()?;
        let k = record.intrinsics;
        check_crop(self.spec.crop_size, k.width as usize, k.height as usize)
            .context("build.crop_size")?;
        let mut points = Vec::new();
        let mut grasps = 0;
        let hold = match (&self.hold, &self.spec.depths) {
            (Some(h), Some(d)) => {
                let solid = h.part.solid().context("part")?;
                let place = h.place.build(&solid).context("place")?;
                Some((h, d, solid, place))
            }
            _ => None,
        };
        let mut depth_counts = DepthCounts::default();
        for (done, frame) in record.frames.iter().enumerate() {
            let (depth, [height, width]) = frames.depth(frame.index)?;
            let image = DepthImage {
                width,
                height,
                depth: &depth,
            };
            let mask = match hold {
                Some(_) => frames.part_mask(frame.index)?,
                None => Vec::new(),
            };
            let view = DepthView {
                width,
                height,
                depth: &depth,
                mask: Some(&mask),
            };
            let t_world_camera = Pose3::from(&frame.camera_pose);
            let t_world_object = Pose3::from(&frame.object_pose);
            let scene = Scene::new("pick", t_world_object, &[])?;
            let hand = hold.as_ref().map(|(h, d, solid, place)| {
                let com = solid.mass_properties().com;
                (
                    *h,
                    *d,
                    Sampler::new(solid, com, &scene, &h.gripper, &h.sampler),
                    Sampler::new(solid, com, place, &h.gripper, &h.sampler),
                    max_width_px(&view, &k, h.gripper_width_m),
                )
            });
            for g in &frame.grasps {
                grasps += 1;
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
                let pose = |angle: f64| pose_at(angle, g.depth);
                let crop = grasp_crop(&image, g.u, g.v, g.angle, self.spec.crop_size);
                if let Some((h, d, pick, place, width_px)) = &hand {
                    let planar = ImageGrasp::new(g.u, g.v, g.angle, g.depth);
                    let table = Table::under(&t_world_camera, &view, &planar, *width_px);
                    for &offset in &d.offsets_m {
                        let at = ImageGrasp::new(g.u, g.v, g.angle, table.nearest_depth + offset);
                        let t_world_tcp =
                            t_world_camera * at.t_camera_grasp(&k, h.approach, &table);
                        let t_object_tcp = t_world_object.inverse() * t_world_tcp;
                        let held = pick.close(&t_object_tcp).is_ok();
                        let placeable = held && place.close(&t_object_tcp).is_ok();
                        let valid = placeable && g.valid;
                        depth_counts.datapoints += 1;
                        depth_counts.held += usize::from(held);
                        depth_counts.held_and_placeable += usize::from(placeable);
                        depth_counts.positives += usize::from(valid);
                        points.push(Datapoint {
                            image: crop.clone(),
                            hand_pose: pose_at(g.angle, at.depth),
                            label: if valid { 1.0 } else { 0.0 },
                            frame: frame.index,
                            object: 0,
                            pose: 0,
                        });
                    }
                }
                points.push(Datapoint {
                    image: crop,
                    hand_pose: pose(g.angle),
                    label: if g.valid { 1.0 } else { 0.0 },
                    frame: frame.index,
                    object: 0,
                    pose: 0,
                });
                for offset in negative_offsets_deg() {
                    let angle = g.angle + offset.to_radians();
                    points.push(Datapoint {
                        image: grasp_crop(&image, g.u, g.v, angle, self.spec.crop_size),
                        hand_pose: pose(angle),
                        label: 0.0,
                        frame: frame.index,
                        object: 0,
                        pose: 0,
                    });
                }
            }
            ctx.progress(done as u64 + 1, record.frames.len() as u64);
        }
        if !points.iter().any(|p| p.label > 0.0) {
            bail!(
                "the dataset would have no positive: {} frames show the part ({} out of view), \
                 with {grasps} grasps and none valid; a fine-tune on it would learn only to say \
                 no. The label stage must find valid pick grasps and the frames must show them \
                 (`render.frames`, `render.placement`, `render.camera`)",
                record.frames.len(),
                record.invisible_frames.len()
            );
        }
        let dataset = write_dataset(
            &DatasetFolder::at(ctx.out_dir()),
            &points,
            TASK_LABELS,
            SplitBy::Image,
            self.seed,
            self.spec.val_fraction,
        )?;
        let summary = BuildRecord {
            frames: record.frames.len(),
            grasps,
            dataset,
            depths: hold.map(|_| depth_counts),
        };
        for line in built(&summary) {
            ctx.log(line);
        }
        BuildOutput::RECORD.write(ctx.out_dir(), &summary)
    }
}

/// `merge`: several build stages' datasets as one, each keeping its split
/// (`dataset::dexnet::merge_task_datasets`): what one network for a whole assembly trains on.
pub struct MergeStage {
    /// The builds in order (an assembly's steps'), each the input named by its step.
    pub builds: Vec<Upstream<BuildOutput>>,
}

impl Produces for MergeStage {
    type Output = BuildOutput;
}

impl Stage for MergeStage {
    fn kind(&self) -> &'static str {
        "merge"
    }
    fn expected_seconds(&self) -> f64 {
        1.0
    }
    fn version(&self) -> u32 {
        1
    }
    fn params(&self) -> Json {
        // The inputs enter the key by role; the order they are merged in enters here.
        let order: Vec<&str> = self.builds.iter().map(Upstream::role).collect();
        serde_json::json!({ "order": order })
    }
    fn inputs(&self) -> Vec<Input> {
        self.builds.iter().map(Upstream::input).collect()
    }
    fn outputs(&self) -> Vec<String> {
        vec![BuildOutput::RECORD.declared(), DatasetFolder::declared()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let mut datasets = Vec::new();
        let mut summary = BuildRecord {
            frames: 0,
            grasps: 0,
            dataset: DatasetStats::default(),
            depths: None,
        };
        for build in &self.builds {
            let out = ctx.read(build)?;
            let record = out.record()?;
            summary.frames += record.frames;
            summary.grasps += record.grasps;
            if let Some(d) = record.depths {
                let sum = summary.depths.get_or_insert_with(DepthCounts::default);
                sum.datapoints += d.datapoints;
                sum.held += d.held;
                sum.held_and_placeable += d.held_and_placeable;
                sum.positives += d.positives;
            }
            datasets.push(out.dataset());
        }
        summary.dataset = merge_task_datasets(&DatasetFolder::at(ctx.out_dir()), &datasets)?;
        for line in built(&summary) {
            ctx.log(line);
        }
        BuildOutput::RECORD.write(ctx.out_dir(), &summary)
    }
}

/// What `show` says of a build artifact.
pub fn findings(out: &Path) -> Result<Vec<String>> {
    Ok(built(&BuildOutput::at(out).record()?))
}

fn built(b: &BuildRecord) -> Vec<String> {
    let d = &b.dataset;
    let mut lines = vec![format!(
        "{} frames, {} grasps in them: {} datapoints, {} positive ({:.2}%); {} to train, {} to \
         validate: every datapoint of {} whole frames (the split holds out `build.val_fraction` \
         of the frames that have datapoints, rounded, at least one)",
        b.frames,
        b.grasps,
        d.datapoints,
        d.positives,
        100.0 * d.positive_rate,
        d.train,
        d.val,
        d.val_groups.len()
    )];
    if let Some(depths) = &b.depths {
        lines.push(format!(
            "depth datapoints: {}, of which the hand holds the part in {}, {} of these clear of \
             the place scene, and {} are valid",
            depths.datapoints, depths.held, depths.held_and_placeable, depths.positives
        ));
    }
    lines
}
