//! One time line for an assembly's episodes: episode after episode, and in each the trials of
//! the steps it attempted, in assembly order, copied from the steps' own recordings (trial k
//! of every step makes episode k) and shifted so that each step starts where the one before
//! ended. The messages, their schemas and topics are the steps' own, so Foxglove's panels
//! show one part picked and placed after the other, the scene changing with each step.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};
use foxglove::messages::{
    CameraCalibration, FrameTransforms, ImageAnnotations, Log, PointCloud, RawImage, SceneUpdate,
};
use foxglove::{Decode, Encode};
use mcap::records::MessageHeader;

use super::messages::timestamp;
use super::{SECOND_NS, topic};

/// The message `data` on `topic` with every stamp inside it set to `ns`: Foxglove looks frames
/// and entities up by these, so they move with the message on the new time line.
fn restamp(topic: &str, data: &[u8], ns: u64) -> Result<Vec<u8>> {
    fn re<M: Decode + Encode>(data: &[u8], f: impl FnOnce(&mut M)) -> Result<Vec<u8>> {
        let mut m = M::decode(data).map_err(|e| anyhow::anyhow!("decoding a message: {e}"))?;
        f(&mut m);
        let mut out = Vec::with_capacity(data.len());
        m.encode(&mut out)
            .map_err(|e| anyhow::anyhow!("encoding a message: {e}"))?;
        Ok(out)
    }
    let t = Some(timestamp(ns));
    match topic {
        topic::DEPTH => re(data, |m: &mut RawImage| m.timestamp = t),
        topic::CALIBRATION => re(data, |m: &mut CameraCalibration| m.timestamp = t),
        topic::POINTS => re(data, |m: &mut PointCloud| m.timestamp = t),
        topic::ANNOTATIONS => re(data, |m: &mut ImageAnnotations| {
            m.circles.iter_mut().for_each(|c| c.timestamp = t);
            m.points.iter_mut().for_each(|p| p.timestamp = t);
            m.texts.iter_mut().for_each(|x| x.timestamp = t);
        }),
        topic::TF | topic::SIM_TF => re(data, |m: &mut FrameTransforms| {
            m.transforms.iter_mut().for_each(|x| x.timestamp = t);
        }),
        topic::SCENE | topic::SIM_SCENE => re(data, |m: &mut SceneUpdate| {
            m.entities.iter_mut().for_each(|e| e.timestamp = t);
            m.deletions.iter_mut().for_each(|d| d.timestamp = t);
        }),
        topic::LOG => re(data, |m: &mut Log| m.timestamp = t),
        other => bail!("a message on {other}, which recordings do not have"),
    }
}

/// One message of a step's recording, its time counted from its trial's start.
struct Copied {
    topic: String,
    offset_ns: u64,
    data: Vec<u8>,
}

/// One trial of a step's recording: its messages and how long it lasts.
#[derive(Default)]
struct TrialMessages {
    start_ns: u64,
    length_ns: u64,
    messages: Vec<Copied>,
}

/// A topic's channel as the output registers it again.
struct ChannelSchema {
    name: String,
    encoding: String,
    data: Vec<u8>,
    message_encoding: String,
}

/// A step's recording cut into its trials, each starting at its depth image.
struct Trials {
    trials: Vec<TrialMessages>,
    schemas: BTreeMap<String, ChannelSchema>,
}

fn read_trials(path: &Path) -> Result<Trials> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut trials: Vec<TrialMessages> = Vec::new();
    let mut schemas = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes)
        .with_context(|| format!("{} is no MCAP file", path.display()))?
    {
        let m = message.with_context(|| format!("reading {}", path.display()))?;
        let channel = &m.channel;
        if !schemas.contains_key(&channel.topic) {
            let schema = channel.schema.as_ref().with_context(|| {
                format!("{}: topic {} has no schema", path.display(), channel.topic)
            })?;
            schemas.insert(
                channel.topic.clone(),
                ChannelSchema {
                    name: schema.name.clone(),
                    encoding: schema.encoding.clone(),
                    data: schema.data.to_vec(),
                    message_encoding: channel.message_encoding.clone(),
                },
            );
        }
        if channel.topic == topic::DEPTH {
            trials.push(TrialMessages {
                start_ns: m.log_time,
                ..TrialMessages::default()
            });
        }
        let Some(trial) = trials.last_mut() else {
            bail!(
                "{}: a message on {} before the first trial's depth image",
                path.display(),
                channel.topic
            );
        };
        let offset_ns = m.log_time - trial.start_ns;
        trial.length_ns = trial.length_ns.max(offset_ns);
        trial.messages.push(Copied {
            topic: channel.topic.clone(),
            offset_ns,
            data: m.data.into_owned(),
        });
    }
    Ok(Trials { trials, schemas })
}

/// Writes `out` from the steps' recordings (in assembly order) and, per episode, how many
/// steps it attempted (those it placed and the one it stopped at); returns the messages
/// written.
pub fn chain_episodes(steps: &[PathBuf], attempted: &[usize], out: &Path) -> Result<usize> {
    let steps: Vec<Trials> = steps
        .iter()
        .map(|p| read_trials(p))
        .collect::<Result<_>>()?;
    let file = File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .library("orchestrate")
        .create(BufWriter::new(file))?;
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    for name in topic::ALL {
        if let Some(c) = steps.iter().find_map(|s| s.schemas.get(name)) {
            let schema_id = writer.add_schema(&c.name, &c.encoding, &c.data)?;
            let id = writer.add_channel(schema_id, name, &c.message_encoding, &BTreeMap::new())?;
            channels.insert(name.to_string(), id);
        }
    }
    let (mut clock_ns, mut sequence) = (0u64, 0u32);
    for (k, &n) in attempted.iter().enumerate() {
        for (j, step) in steps.iter().take(n).enumerate() {
            let Some(trial) = step.trials.get(k) else {
                bail!("step {} has no trial {k} in its recording", j + 1);
            };
            for m in &trial.messages {
                let log_time = clock_ns + m.offset_ns;
                let data = restamp(&m.topic, &m.data, log_time)?;
                writer.write_to_known_channel(
                    &MessageHeader {
                        channel_id: channels[&m.topic],
                        sequence,
                        log_time,
                        publish_time: log_time,
                    },
                    &data,
                )?;
                sequence += 1;
            }
            clock_ns += trial.length_ns + SECOND_NS;
        }
    }
    writer.finish()?;
    Ok(sequence as usize)
}
