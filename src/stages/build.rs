//! `build`: the Dex-Net 2.0 dataset from the rendered frames: a grasp-aligned crop per grasp
//! plus 12 turned negatives.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::to_params;

use super::render::RenderOutput;
use crate::artifact::{DatasetFolder, Record};
use crate::dataset::crop::{DepthImage, check_crop, grasp_crop, negative_offsets_deg};
use crate::dataset::dexnet::{Datapoint, DatasetStats, SplitBy, TASK_LABELS, write_dataset};
use crate::engine::{Context, Input, Stage};

/// The build stage's output folder: `build.json` and the dataset folder.
pub struct BuildOutput<'a> {
    dir: &'a Path,
}

impl<'a> BuildOutput<'a> {
    const RECORD: Record<BuildRecord> =
        Record::new("build.json", "a build file of the build stage");

    pub fn at(dir: &'a Path) -> Self {
        BuildOutput { dir }
    }

    /// What went into the dataset.
    pub fn record(&self) -> Result<BuildRecord> {
        Self::RECORD.read(self.dir)
    }

    pub fn dataset(&self) -> PathBuf {
        DatasetFolder::at(self.dir)
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BuildSpec {
    /// Side of the square cropped around each grasp before resizing to 32 x 32 (px).
    #[serde(default = "default_crop")]
    pub crop_size: usize,
    #[serde(default = "default_val")]
    pub val_fraction: f64,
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
        }
    }
}

/// What a build stage's key covers.
#[derive(Serialize)]
struct Params<'a> {
    seed: u64,
    spec: &'a BuildSpec,
}

pub struct BuildStage {
    pub seed: u64,
    pub spec: BuildSpec,
    /// The render stage instance whose frames it crops.
    pub frames_task: String,
}

/// `build.json`: what went into the dataset.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BuildRecord {
    pub frames: usize,
    pub grasps: usize,
    pub dataset: DatasetStats,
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
        })
    }
    fn inputs(&self) -> Vec<Input> {
        vec![Input::task("frames", &self.frames_task)]
    }
    fn outputs(&self) -> Vec<String> {
        vec![BuildOutput::RECORD.declared(), DatasetFolder::declared()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let frames = RenderOutput::at(ctx.input("frames")?);
        let record = frames.record()?;
        let k = record.intrinsics;
        check_crop(self.spec.crop_size, k.width as usize, k.height as usize)
            .context("build.crop_size")?;
        let mut points = Vec::new();
        let mut grasps = 0;
        for (done, frame) in record.frames.iter().enumerate() {
            let (depth, [height, width]) = frames.depth(frame.index)?;
            let image = DepthImage {
                width,
                height,
                depth: &depth,
            };
            for g in &frame.grasps {
                grasps += 1;
                let pose = |angle: f64| {
                    [
                        g.v as f32,
                        g.u as f32,
                        g.depth as f32,
                        angle as f32,
                        (g.v - k.cy) as f32,
                        (g.u - k.cx) as f32,
                        g.width_px as f32,
                    ]
                };
                points.push(Datapoint {
                    image: grasp_crop(&image, g.u, g.v, g.angle, self.spec.crop_size),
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
        };
        ctx.log(format!("{summary:?}"));
        BuildOutput::RECORD.write(ctx.out_dir(), &summary)
    }
}
