//! `render`: depth images of the part at random table poses, with the labelled pick grasps
//! carried into each image.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use parry3d_f64::math::Pose3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::label::LabelOutput;
use super::{CameraSpec, PartSpec, is_true, is_zero};
use crate::artifact::{Record, write_json};
use crate::dataset::npz::{read_npz, write_npz};
use crate::engine::stage::ALL_THREADS;
use crate::engine::{Context, Declared, Output, Produces, Stage, Upstream};
use crate::grasp::record::{Labels, PoseRecord};
use crate::render::camera::Intrinsics;
use crate::render::depth::{PART_ID, TABLE_ID, render_part};
use crate::render::frames::{
    CameraJitter, Grasp2d, LabelledGrasp, POSE, Placement, ProjectionCounts, frame_pose, frame_rng,
    in_replicate, project_grasps, read_gray_png, write_closeup, write_gray_png, write_preview,
};
use crate::render::noise::{self, NoiseSpec};
use crate::scene::{Resting, rest_on_table};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "render";

/// The render stage's output folder: `frames.json`, and per frame in view `depth_NNNNN.npz`
/// (float32 metres along the optical axis), `mask_NNNNN.png` (one id per object),
/// `preview_NNNNN.png` (the whole frame), `closeup_NNNNN.png` (the part enlarged, each grasp a
/// jaw of its width) and `grasps_NNNNN.json`. The only code that knows those names.
pub struct RenderOutput {
    dir: PathBuf,
}

impl Output for RenderOutput {
    fn at(dir: &Path) -> Self {
        RenderOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl RenderOutput {
    const RECORD: Record<FramesRecord> =
        Record::new("frames.json", "a frames file of the render stage");

    /// The files the stage declares; the per-frame ones depend on what is in view.
    fn declared() -> Vec<String> {
        vec![Self::RECORD.declared()]
    }

    /// `frames.json`: the camera and every frame in view.
    pub fn record(&self) -> Result<FramesRecord> {
        Self::RECORD.read(&self.dir)
    }

    fn write_record(&self, record: &FramesRecord) -> Result<()> {
        Self::RECORD.write(&self.dir, record)
    }

    pub fn depth_path(&self, index: u64) -> PathBuf {
        self.dir.join(format!("depth_{index:05}.npz"))
    }

    pub fn mask_path(&self, index: u64) -> PathBuf {
        self.dir.join(format!("mask_{index:05}.png"))
    }

    fn preview_path(&self, index: u64) -> PathBuf {
        self.dir.join(format!("preview_{index:05}.png"))
    }

    fn closeup_path(&self, index: u64) -> PathBuf {
        self.dir.join(format!("closeup_{index:05}.png"))
    }

    fn grasps_path(&self, index: u64) -> PathBuf {
        self.dir.join(format!("grasps_{index:05}.json"))
    }

    /// A frame's depth image and its shape (rows, columns).
    pub fn depth(&self, index: u64) -> Result<(Vec<f32>, [usize; 2])> {
        let path = self.depth_path(index);
        let (depth, shape) = read_npz::<f32>(&path)?;
        match shape[..] {
            [rows, cols] => Ok((depth, [rows, cols])),
            _ => anyhow::bail!("{}: a depth image of shape {shape:?}", path.display()),
        }
    }

    /// Frame `index`'s pixels that see the part (its mask, the table left out).
    pub fn part_mask(&self, index: u64) -> Result<Vec<bool>> {
        let (mask, _) = read_gray_png(&self.mask_path(index))?;
        Ok(mask.iter().map(|&m| m != TABLE_ID).collect())
    }
}

#[derive(Clone, Debug, Declared)]
pub struct RenderStage {
    #[key(input, with = PartSpec::key_form)]
    pub part: PartSpec,
    pub resting: Resting,
    pub camera: CameraSpec,
    pub first_frame: u64,
    pub frames: u64,
    pub placement: Placement,
    pub camera_jitter: Option<CameraJitter>,
    pub noise: NoiseSpec,
    /// The label stage's output: its grasps are carried into the frames when
    /// `carries_grasps` (training), and under `resting: first_valid` it says the pose.
    #[key(input)]
    pub labels: Option<Upstream<LabelOutput>>,
    /// Whether the frames carry the labelled grasps (training) or show the part alone
    /// (evaluation). In the key as `labelled: false` for unlabelled frames and absent for
    /// labelled ones, so that training frames keep the keys they had before evaluation frames
    /// existed.
    #[key(rename = "labelled", absent_if = is_true)]
    pub carries_grasps: bool,
    /// The training replicate: 0 renders every frame as it always was, another number draws
    /// each frame's streams anew (`render::frames::in_replicate`). Absent in replicate 0, so
    /// that its keys are those from before replicates.
    #[key(absent_if = is_zero)]
    pub replicate: u64,
}

/// `frames.json`: the camera, each frame's part pose and grasp count, and what was dropped.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FramesRecord {
    pub intrinsics: Intrinsics,
    pub t_world_camera: PoseRecord,
    pub frames: Vec<FrameRecord>,
    /// Frames in which the part is not visible: reported, and no files written for them.
    pub invisible_frames: Vec<u64>,
    pub grasps: ProjectionCounts,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameRecord {
    pub index: u64,
    pub object_pose: PoseRecord,
    pub camera_pose: PoseRecord,
    pub grasps: Vec<Grasp2d>,
}

impl Produces for RenderStage {
    type Output = RenderOutput;
}

impl Stage for RenderStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn threads(&self) -> usize {
        ALL_THREADS
    }
    fn expected_seconds(&self) -> f64 {
        0.015 * self.frames as f64
    }
    fn version(&self) -> u32 {
        // 4: closeup_NNNNN.png beside each preview.
        4
    }
    fn outputs(&self) -> Vec<String> {
        RenderOutput::declared()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let k = self
            .camera
            .intrinsics
            .resolve()
            .context("camera intrinsics")?;
        let t_world_camera = self
            .camera
            .extrinsics
            .resolve()
            .context("camera extrinsics")?;
        let solid = self.part.solid().context("part")?;
        let labels = self.labels.as_ref().map(|l| ctx.read(l)).transpose()?;
        let resting = match &labels {
            Some(l) => l.resting(&self.resting)?,
            None => self.resting.clone(),
        };
        let t_table_object = rest_on_table(&solid, &resting, [0.0, 0.0])?;
        let grasps = match &labels {
            Some(l) if self.carries_grasps => labelled(&l.labels()?),
            _ => Vec::new(),
        };
        let out_dir = ctx.out_dir().to_path_buf();
        let out = RenderOutput::at(&out_dir);
        let indices: Vec<u64> = (self.first_frame..self.first_frame + self.frames).collect();
        let finished = std::sync::atomic::AtomicU64::new(0);
        let progress = &*ctx;
        let one = |index: u64| -> Result<Option<(FrameRecord, ProjectionCounts)>> {
            let stream = |purpose: &str| frame_rng(&in_replicate(purpose, self.replicate), index);
            let t_world_object = frame_pose(&t_table_object, &self.placement, &mut stream(POSE));
            let t_world_camera = match &self.camera_jitter {
                None => t_world_camera,
                Some(j) => self
                    .camera
                    .extrinsics
                    .jittered(j.position_m, j.target_m, &mut stream("camera"))
                    .resolve()
                    .with_context(|| format!("frame {index}: the jittered camera"))?,
            };
            let mut frame = render_part(&k, &t_world_camera, &solid, &t_world_object);
            if !frame.mask.contains(&PART_ID) {
                return Ok(None);
            }
            let (grasps_2d, counts) = project_grasps(
                &k,
                &(t_world_camera.inverse() * t_world_object),
                &grasps,
                &frame,
                PART_ID,
            );
            noise::apply(
                &mut frame.depth,
                frame.width,
                frame.height,
                &self.noise,
                &mut stream("noise"),
            );
            write_npz(
                &out.depth_path(index),
                &frame.depth,
                &[frame.height, frame.width],
            )?;
            write_gray_png(
                &out.mask_path(index),
                frame.width,
                frame.height,
                &frame.mask,
            )?;
            write_preview(&out.preview_path(index), &frame, &grasps_2d)?;
            write_closeup(&out.closeup_path(index), &frame, &grasps_2d)?;
            let record = FrameRecord {
                index,
                object_pose: (&t_world_object).into(),
                camera_pose: (&t_world_camera).into(),
                grasps: grasps_2d,
            };
            // One JSON per frame as in the paper, besides the collected frames.json.
            write_json(&out.grasps_path(index), &record)?;
            Ok(Some((record, counts)))
        };
        // Frames are independent: on the stage's threads, the record in frame order.
        let results: Vec<(u64, Result<Option<(FrameRecord, ProjectionCounts)>>)> = indices
            .par_iter()
            .map(|&i| {
                let result = one(i);
                let done = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress.progress(done, self.frames);
                (i, result)
            })
            .collect();
        let mut record = FramesRecord {
            intrinsics: k,
            t_world_camera: (&t_world_camera).into(),
            frames: Vec::new(),
            invisible_frames: Vec::new(),
            grasps: ProjectionCounts::default(),
        };
        for (index, result) in results {
            match result? {
                Some((frame, counts)) => {
                    record.grasps.projected += counts.projected;
                    record.grasps.out_of_view += counts.out_of_view;
                    record.grasps.hidden += counts.hidden;
                    record.frames.push(frame);
                }
                None => {
                    ctx.log(format!(
                        "frame {index}: the part is not in view; no files written"
                    ));
                    record.invisible_frames.push(index);
                }
            }
        }
        ctx.log(rendered(&record));
        out.write_record(&record)?;
        Ok(())
    }
}

/// The label stage's grasps, valid and not, in the object frame.
/// The labelled grasps, valid and not, as the frames carry them.
fn labelled(labels: &Labels) -> Vec<LabelledGrasp> {
    labels
        .valid
        .iter()
        .map(|g| (g, true))
        .chain(labels.invalid.iter().map(|g| (g, false)))
        .map(|(g, valid)| LabelledGrasp {
            t_object_grasp: Pose3::from(&g.pose),
            width: g.width,
            valid,
        })
        .collect()
}

/// What `show` says of a render artifact.
pub fn findings(out: &Path) -> Result<Vec<String>> {
    Ok(vec![rendered(&RenderOutput::at(out).record()?)])
}

fn rendered(r: &FramesRecord) -> String {
    format!(
        "{} frames with the part in view, {} without; {} labelled grasps in them ({} out of \
         view, {} hidden: their centre pixel sees something else, the table through a hole or \
         another face in front, so the image shows no grasp there)",
        r.frames.len(),
        r.invisible_frames.len(),
        r.grasps.projected,
        r.grasps.out_of_view,
        r.grasps.hidden
    )
}
