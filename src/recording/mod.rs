//! Recordings of an evaluation's trials in MCAP with Foxglove's message types, for its 3D
//! and image panels: per trial the depth image the policy saw with its calibration and the
//! planned grasp drawn on it, the depth as a point cloud, the scene, the hand and the arm's
//! link capsules, the frames of every link at each pose the robot check visited, the outcome
//! as a log line, and where the trial was simulated the part, the hand and the fingers as the
//! simulation moved them (`/sim/tf`, `/sim/scene`).
//!
//! The time line is the recording's own: trial after trial, each starting with its image and
//! scene, then one second of log time per pick-and-place step (its poses spread over it),
//! then the simulation in its own time (sampled about 30 times a second).
//! Messages are protobuf with the schemas' descriptors, written by the `mcap` crate in zstd
//! chunks with a summary and indexes, single-threaded so that the bytes do not depend on the
//! machine's cores.

mod chain;
mod messages;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use foxglove::Encode;
use foxglove::messages::{
    CameraCalibration, FrameTransforms, ImageAnnotations, Log, PointCloud, RawImage, SceneEntity,
    SceneUpdate,
};
use mcap::records::MessageHeader;
use parry3d_f64::math::Pose3;

use crate::dynamics::Sample;
use crate::evaluate::Trial;
use crate::grasp::gripper::Gripper;
use crate::render::camera::Intrinsics;
use crate::robot::collision::Arm;
use crate::robot::pick_place::Motion;
use crate::scene::{Obstacle, Solid};

pub use chain::chain_episodes;
pub use messages::{LINK_FRAMES, POINT_STRIDE_PX};

/// The topics, in the order their channels are registered.
pub mod topic {
    pub const DEPTH: &str = "/camera/depth";
    pub const CALIBRATION: &str = "/camera/calibration";
    pub const POINTS: &str = "/camera/points";
    pub const ANNOTATIONS: &str = "/camera/annotations";
    pub const TF: &str = "/tf";
    pub const SCENE: &str = "/scene";
    pub const LOG: &str = "/log";
    pub const SIM_TF: &str = "/sim/tf";
    pub const SIM_SCENE: &str = "/sim/scene";
    pub const ALL: [&str; 9] = [
        DEPTH,
        CALIBRATION,
        POINTS,
        ANNOTATIONS,
        TF,
        SCENE,
        LOG,
        SIM_TF,
        SIM_SCENE,
    ];
}

/// Log time between a trial's start (its image and scene) and its first step, and after its
/// last step.
const SECOND_NS: u64 = 1_000_000_000;

/// What every trial of a recording shares: the camera, the part, the hand, the robot and
/// the scene's boxes; `source` (the model and the set) starts each log line.
pub struct Setup<'a> {
    pub intrinsics: &'a Intrinsics,
    pub solid: &'a Solid,
    pub gripper: &'a Gripper,
    pub arm: &'a Arm,
    /// The scene's boxes in the world frame, by name.
    pub boxes: Vec<Obstacle>,
    pub source: String,
}

/// One trial to record: its verdicts, the motion its robot check visited, its simulation
/// (none where it was not simulated), the depth image the policy saw (rows x cols, metres)
/// and where the camera and the part were.
pub struct TrialView<'a> {
    pub trial: &'a Trial,
    pub motion: &'a Motion,
    pub simulated: &'a [Sample],
    pub depth: &'a [f32],
    pub shape: [usize; 2],
    pub t_world_camera: Pose3,
    pub t_world_object: Pose3,
}

/// A channel's id in the file.
#[derive(Clone, Copy)]
struct Channels {
    depth: u16,
    calibration: u16,
    points: u16,
    annotations: u16,
    tf: u16,
    scene: u16,
    log: u16,
    sim_tf: u16,
    sim_scene: u16,
}

/// Writes trials one after another into an MCAP file.
pub struct Recorder<'a, W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: Channels,
    setup: Setup<'a>,
    /// The scene's entities that every trial shows.
    statics: Vec<SceneEntity>,
    sequence: u32,
    /// Where the next trial starts on the log time line.
    clock_ns: u64,
    trials: usize,
}

impl<'a> Recorder<'a, BufWriter<File>> {
    pub fn create(path: &Path, setup: Setup<'a>) -> Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Recorder::new(BufWriter::new(file), setup)
            .with_context(|| format!("writing {}", path.display()))
    }
}

impl<'a, W: Write + Seek> Recorder<'a, W> {
    pub fn new(out: W, setup: Setup<'a>) -> Result<Self> {
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .library("orchestrate")
            .create(out)?;
        let channels = Channels {
            depth: channel::<RawImage, _>(&mut writer, topic::DEPTH)?,
            calibration: channel::<CameraCalibration, _>(&mut writer, topic::CALIBRATION)?,
            points: channel::<PointCloud, _>(&mut writer, topic::POINTS)?,
            annotations: channel::<ImageAnnotations, _>(&mut writer, topic::ANNOTATIONS)?,
            tf: channel::<FrameTransforms, _>(&mut writer, topic::TF)?,
            scene: channel::<SceneUpdate, _>(&mut writer, topic::SCENE)?,
            log: channel::<Log, _>(&mut writer, topic::LOG)?,
            sim_tf: channel::<FrameTransforms, _>(&mut writer, topic::SIM_TF)?,
            sim_scene: channel::<SceneUpdate, _>(&mut writer, topic::SIM_SCENE)?,
        };
        let statics = messages::static_entities(&setup, messages::timestamp(0));
        Ok(Recorder {
            writer,
            channels,
            statics,
            setup,
            sequence: 0,
            clock_ns: 0,
            trials: 0,
        })
    }

    /// Appends a trial to the time line.
    pub fn record(&mut self, view: &TrialView) -> Result<()> {
        let start = self.clock_ns;
        let (times, steps_end) =
            messages::waypoint_times(&view.motion.waypoints, start + SECOND_NS);
        let stamp = messages::timestamp(start);
        let k = self.setup.intrinsics;
        let t_object_grasp = view
            .trial
            .t_world_tcp
            .as_ref()
            .map(|t| view.t_world_object.inverse() * Pose3::from(t));
        let ch = self.channels;
        self.write(
            ch.depth,
            start,
            &messages::raw_image(view.depth, view.shape, stamp),
        )?;
        self.write(ch.calibration, start, &messages::calibration(k, stamp))?;
        self.write(
            ch.points,
            start,
            &messages::point_cloud(view.depth, view.shape, k, stamp),
        )?;
        let frames = messages::trial_frames(
            self.setup.arm,
            &view.t_world_camera,
            &view.t_world_object,
            t_object_grasp.as_ref(),
            stamp,
        );
        self.write(ch.tf, start, &frames)?;
        let gripper = self.setup.gripper;
        let scene = messages::trial_scene(&self.statics, gripper, view.trial, stamp);
        self.write(ch.scene, start, &scene)?;
        let log = messages::log_line(&self.setup.source, view.trial, stamp);
        self.write(ch.log, start, &log)?;
        if let Some(annotations) = messages::annotations(view.trial, k, gripper, stamp) {
            self.write(ch.annotations, start, &annotations)?;
        }
        let motion = view.motion;
        let stopped_at = match motion.hand_alone {
            Some(_) => None,
            None => motion.waypoints.len().checked_sub(1),
        };
        for (i, (w, &at)) in motion.waypoints.iter().zip(&times).enumerate() {
            let stamp = messages::timestamp(at);
            let collision = motion.collision.as_ref().filter(|_| Some(i) == stopped_at);
            let hand = messages::hand_scene(
                &self.statics,
                gripper,
                w.opening,
                messages::at_tcp(),
                collision,
                stamp,
            );
            self.write(
                ch.tf,
                at,
                &messages::waypoint_frames(self.setup.arm, w, stamp),
            )?;
            self.write(ch.scene, at, &hand)?;
        }
        let mut end = steps_end;
        if let Some((t_world_tcp, opening)) = &motion.hand_alone {
            let stamp = messages::timestamp(end);
            let at = messages::in_world(t_world_tcp);
            let collision = motion.collision.as_ref();
            let hand = messages::hand_scene(&self.statics, gripper, *opening, at, collision, stamp);
            self.write(ch.scene, end, &hand)?;
            end += SECOND_NS;
        }
        if let Some(last) = view.simulated.last() {
            let stamp = messages::timestamp(end);
            let bodies = messages::sim_scene(self.setup.solid, gripper, stamp);
            self.write(ch.sim_scene, end, &bodies)?;
            for sample in view.simulated {
                let at = end + (sample.t * 1e9).round() as u64;
                let frames = messages::sim_frames(sample, messages::timestamp(at));
                self.write(ch.sim_tf, at, &frames)?;
            }
            end += (last.t * 1e9).round() as u64;
        }
        self.clock_ns = end + SECOND_NS;
        self.trials += 1;
        Ok(())
    }

    /// Ends the file: the summary, the indexes and the footer.
    pub fn finish(mut self) -> Result<usize> {
        self.writer.finish()?;
        Ok(self.trials)
    }

    fn write<T: Encode>(&mut self, channel_id: u16, log_time: u64, message: &T) -> Result<()> {
        let mut data = Vec::with_capacity(message.encoded_len().unwrap_or(256));
        message
            .encode(&mut data)
            .map_err(|e| anyhow::anyhow!("encoding a message: {e}"))?;
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time,
                publish_time: log_time,
            },
            &data,
        )?;
        self.sequence += 1;
        Ok(())
    }
}

/// Registers `T`'s schema (its protobuf descriptor) and a channel of it on `topic`.
fn channel<T: Encode, W: Write + Seek>(writer: &mut mcap::Writer<W>, topic: &str) -> Result<u16> {
    let schema = T::get_schema().context("a Foxglove message without a schema")?;
    let schema_id = writer.add_schema(&schema.name, &schema.encoding, &schema.data)?;
    Ok(writer.add_channel(
        schema_id,
        topic,
        &T::get_message_encoding(),
        &BTreeMap::new(),
    )?)
}

/// The recordings (`.mcap` files) in a folder, at any depth, sorted.
pub fn in_folder(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let path = entry?.path();
        if path.is_dir() {
            found.extend(in_folder(&path)?);
        } else if path.extension().is_some_and(|e| e == "mcap") {
            found.push(path);
        }
    }
    found.sort();
    Ok(found)
}
