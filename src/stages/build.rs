//! `build`: the Dex-Net 2.0 dataset from the rendered frames: a grasp-aligned crop per grasp
//! plus 12 turned copies, and optionally the same grasp at other TCP depths. Labelled as the
//! paper did (the grasp's own label, every turned copy negative) or each datapoint checked as
//! the evaluation judges the grasp it stands for (`build.labels: checked` or `simulated`, the
//! work in `dataset::executed`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context as _, Result, bail};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use parry3d_f64::math::Pose3;

use super::PartSpec;
use super::render::RenderOutput;
use crate::artifact::{DatasetFolder, Record};
use crate::dataset::crop::check_crop;
use crate::dataset::dexnet::{
    DatasetStats, SplitBy, TASK_LABELS, merge_task_datasets, write_dataset,
};
use crate::dataset::executed::{
    CheckedCounts, Checks, DepthCounts, FrameDatapoints, FrameImage, frame_datapoints,
};
use crate::dynamics::{DynamicsSpec, PartBody};
use crate::engine::{Context, Declared, Output, Produces, Stage, Upstream};
use crate::grasp::gripper::{Gripper, TCP_DEPTH_REACH};
use crate::grasp::sampler::SamplerConfig;
use crate::policy::Approach;
use crate::robot::pick_place::RobotSpec;
use crate::scene::SceneSpec;
use crate::spec::invalid::{Checked, expect};

/// These stage kinds' names (`stages::kinds`): a dataset built, and several merged.
pub const KIND: &str = "build";
pub const MERGE_KIND: &str = "merge";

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
    /// How the datapoints are labelled; the paper's way by default (left out of the key's text
    /// then).
    #[serde(default, skip_serializing_if = "DatapointLabels::is_paper")]
    pub labels: DatapointLabels,
}

/// How a datapoint gets its label.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DatapointLabels {
    /// The paper's: a grasp's crop takes the label stage's label, its 12 turned copies are
    /// negatives, a depth datapoint is valid where the grasp is and the hand holds there.
    /// A part that is grasped as well turned (a square post by 90 degrees, a round pin by
    /// any angle) is then shown the same image as valid and as invalid.
    #[default]
    Paper,
    /// Every datapoint, the grasp's own crop, its turned copies and its depths, executed as
    /// the evaluation's policy executes an image grasp (its approach) and labelled valid
    /// exactly where the evaluation's physical criterion would succeed: the closed hand
    /// holds the part on the table (both pads on it, force closure at `sampler.friction`)
    /// and the robot picks it and places it. A grasp the label stage found valid that does
    /// not hold as executed is no positive; a turned copy that holds and places is one.
    Checked,
    /// As `checked`, and every datapoint that holds and places then simulated as the
    /// evaluation's dynamic criterion simulates a trial (`evaluate.dynamics`: the close, the
    /// lift, the tugs, the carry and the insertion with contacts): a positive only where the
    /// part also comes to rest at its place. Flat pads closed on a face a few degrees off
    /// their own turn the part flush with them, so a turned copy the checks attach as planned
    /// is carried turned and can jam; here it is a negative.
    Simulated,
}

impl DatapointLabels {
    fn is_paper(&self) -> bool {
        *self == DatapointLabels::Paper
    }

    /// Whether every datapoint is executed (`checked` or `simulated`).
    pub fn executed(&self) -> bool {
        *self != DatapointLabels::Paper
    }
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
            labels: DatapointLabels::Paper,
        }
    }
}

/// What the datapoints' checks need: the part, the place scene, the hand, the friction it
/// holds with, how the policy turns an image grasp into a TCP pose, and for checked labels
/// the robot.
#[derive(Clone, Debug, Declared)]
pub struct HoldCheck {
    #[key(input, with = PartSpec::key_form)]
    pub part: PartSpec,
    /// Where the part goes next: a grasp that holds but puts the hand into a fixture there
    /// does not serve the task at that depth.
    #[key(input, param)]
    pub place: SceneSpec,
    pub gripper: Gripper,
    pub sampler: SamplerConfig,
    pub approach: Approach,
    /// The policy's widest jaw (m), which sets the jaw line the nearest surface is taken on.
    pub gripper_width_m: f64,
    /// The robot that picks and places: set exactly when the labels are executed (so
    /// depth-only keys stay).
    #[key(input, param, absent_if = Option::is_none)]
    pub robot: Option<RobotSpec>,
    /// The dynamic criterion's physics (the task's friction where it gives none): set exactly
    /// when the labels are simulated (so checked keys stay).
    #[key(absent_if = Option::is_none)]
    pub dynamics: Option<DynamicsSpec>,
}

impl HoldCheck {
    /// What executing the datapoints needs, made once for the dataset.
    fn checks<'a>(&'a self, spec: &'a BuildSpec) -> Result<Checks<'a>> {
        let solid = self.part.solid().context("part")?;
        let place = self.place.build(&solid).context("place")?;
        let dynamics = match &self.dynamics {
            Some(d) => Some((
                d,
                PartBody::of(&solid).context("the part's simulation body")?,
            )),
            None => None,
        };
        Ok(Checks {
            place,
            gripper: &self.gripper,
            sampler: &self.sampler,
            approach: self.approach,
            gripper_width_m: self.gripper_width_m,
            offsets_m: spec.depths.as_ref().map_or(&[], |d| &d.offsets_m),
            robot: self.robot.as_ref(),
            dynamics,
            solid,
        })
    }
}

#[derive(Declared)]
pub struct BuildStage {
    pub seed: u64,
    pub spec: BuildSpec,
    /// The training frames it crops.
    #[key(input)]
    pub frames: Upstream<RenderOutput>,
    /// Set exactly when `spec.depths` is or the labels are checked (so that keys without them
    /// stay).
    #[key(nested, absent_if = Option::is_none)]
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
    /// With checked labels: how many of each kind of datapoint the checks found valid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checked: Option<CheckedCounts>,
}

impl Produces for BuildStage {
    type Output = BuildOutput;
}

impl Stage for BuildStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn expected_seconds(&self) -> f64 {
        1.0
    }
    fn version(&self) -> u32 {
        // 2: obj_labels and pose_labels written.
        // (checked labels are new keys: `labels` enters the key's text only when set.)
        2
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
        let checks = match &self.hold {
            Some(h) => Some(h.checks(&self.spec)?),
            None => None,
        };
        let finished = AtomicU64::new(0);
        let progress = &*ctx;
        let total = record.frames.len() as u64;
        // Frames are independent: on the stage's threads, the datapoints in frame order.
        let per_frame: Vec<FrameDatapoints> = record
            .frames
            .par_iter()
            .map(|frame| {
                let (depth, [height, width]) = frames.depth(frame.index)?;
                let mask = match checks {
                    Some(_) => frames.part_mask(frame.index)?,
                    None => Vec::new(),
                };
                let image = FrameImage {
                    index: frame.index,
                    width,
                    height,
                    depth: &depth,
                    mask: &mask,
                    t_world_camera: Pose3::from(&frame.camera_pose),
                    t_world_object: Pose3::from(&frame.object_pose),
                    grasps: &frame.grasps,
                };
                let out = frame_datapoints(&image, &k, self.spec.crop_size, checks.as_ref());
                progress.progress(finished.fetch_add(1, Ordering::Relaxed) + 1, total);
                out
            })
            .collect::<Result<_>>()?;
        let mut points = Vec::new();
        let mut depth_counts = DepthCounts::default();
        let mut checked_counts = CheckedCounts::default();
        let mut grasps = 0;
        for f in per_frame {
            grasps += f.grasps;
            depth_counts.add(&f.depths);
            checked_counts.add(&f.checked);
            points.extend(f.points);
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
            depths: self.spec.depths.as_ref().map(|_| depth_counts),
            checked: self.spec.labels.executed().then_some(CheckedCounts {
                simulated: self.spec.labels == DatapointLabels::Simulated,
                ..checked_counts
            }),
        };
        for line in built(&summary) {
            ctx.log(line);
        }
        BuildOutput::RECORD.write(ctx.out_dir(), &summary)
    }
}

/// `merge`: several build stages' datasets as one, each keeping its split
/// (`dataset::dexnet::merge_task_datasets`): what one network for a whole assembly trains on.
#[derive(Declared)]
pub struct MergeStage {
    /// The builds in order (an assembly's steps'), each the input named by its step. The
    /// inputs enter the key by role; the order they are merged in enters as `order`.
    #[key(input, rename = "order", with = roles)]
    pub builds: Vec<Upstream<BuildOutput>>,
}

fn roles<T>(upstreams: &[Upstream<T>]) -> Vec<&str> {
    upstreams.iter().map(Upstream::role).collect()
}

impl Produces for MergeStage {
    type Output = BuildOutput;
}

impl Stage for MergeStage {
    fn kind(&self) -> &'static str {
        MERGE_KIND
    }
    fn expected_seconds(&self) -> f64 {
        1.0
    }
    fn version(&self) -> u32 {
        1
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
            checked: None,
        };
        for build in &self.builds {
            let out = ctx.read(build)?;
            let record = out.record()?;
            summary.frames += record.frames;
            summary.grasps += record.grasps;
            if let Some(d) = record.depths {
                summary.depths.get_or_insert_with(Default::default).add(&d);
            }
            if let Some(c) = record.checked {
                summary.checked.get_or_insert_with(Default::default).add(&c);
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
    if let Some(c) = &b.checked {
        let (labels, settles) = match c.simulated {
            true => (
                "simulated",
                ", and the part, simulated with contacts, comes to rest at its place",
            ),
            false => ("checked", ""),
        };
        lines.push(format!(
            "{labels} labels (each datapoint executed as the policy executes it, valid where the \
             hand holds the part and the robot places it{settles}): {} of the {} grasps the \
             label stage found valid, {} of the {} it found invalid, {} of their {} turned \
             copies",
            c.labelled_valid_checked_valid,
            c.labelled_valid,
            c.labelled_invalid_checked_valid,
            c.labelled_invalid,
            c.turned_valid,
            c.turned
        ));
    }
    lines
}
