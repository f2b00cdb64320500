//! Jobs a worker process runs: plain data in, files out, so that the orchestrator can hand
//! libtorch work to `orchestrate-torch` without loading libtorch itself.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};

use super::arch::Architecture;
use super::device::{describe, resolve};
use super::net::{Gqcnn, META_FILE, WEIGHTS_FILE};
use super::numerics::Numerics;
use super::optim::OptimizerState;
use super::planner::{Frame, Planner};
use super::train::{Checkpoint, Curves, Progress, Timings, TrainConfig, finetune, train};
use crate::artifact::Record;
use crate::dataset::dexnet::read_dataset;
use crate::dataset::npz::read_npz;
use crate::grasp::record::PoseRecord;
use crate::policy::cem::Plan;
use crate::policy::spec::PolicySpec;
use crate::render::camera::Intrinsics;
use crate::render::depth::TABLE_ID;
use crate::render::frames::read_gray_png;

/// The output folder of a training job (finetune, pretrain): the model folder `model/` and the
/// learning curves `curves.json`; a pretraining adds the optimiser's state
/// `optimizer.safetensors`, from which the next one resumes. The only code that knows those
/// names.
pub struct TrainedOutput {
    dir: PathBuf,
}

impl TrainedOutput {
    const MODEL: &'static str = "model";
    const CURVES: Record<Curves> = Record::new("curves.json", "the curves of a training job");
    const OPTIMIZER: &'static str = "optimizer.safetensors";

    pub fn at(dir: &Path) -> Self {
        TrainedOutput {
            dir: dir.to_path_buf(),
        }
    }

    /// The files a training job writes, relative to its output folder.
    pub fn declared() -> Vec<String> {
        vec![
            format!("{}/{META_FILE}", Self::MODEL),
            format!("{}/{WEIGHTS_FILE}", Self::MODEL),
            Self::CURVES.declared(),
        ]
    }

    /// What a pretraining writes: the above and the optimiser's state.
    pub fn declared_resumable() -> Vec<String> {
        let mut files = Self::declared();
        files.push(Self::OPTIMIZER.to_string());
        files
    }

    fn optimizer(&self) -> PathBuf {
        self.dir.join(Self::OPTIMIZER)
    }

    /// The model folder, as `Gqcnn::load` takes it.
    pub fn model(&self) -> PathBuf {
        self.dir.join(Self::MODEL)
    }

    pub fn curves(&self) -> Result<Curves> {
        Self::CURVES.read(&self.dir)
    }

    fn write(&self, net: &Gqcnn, recipe: serde_json::Value, curves: &Curves) -> Result<()> {
        net.save(&self.model(), recipe)?;
        Self::CURVES.write(&self.dir, curves)
    }
}

/// The output folder of a planning job: `plans.json`.
pub struct PlansOutput {
    dir: PathBuf,
}

impl PlansOutput {
    const PLANS: Record<PlansRecord> = Record::new("plans.json", "a plans file of a planning job");

    pub fn at(dir: &Path) -> Self {
        PlansOutput {
            dir: dir.to_path_buf(),
        }
    }

    pub fn declared() -> Vec<String> {
        vec![Self::PLANS.declared()]
    }

    pub fn plans(&self) -> Result<PlansRecord> {
        Self::PLANS.read(&self.dir)
    }

    fn write(&self, record: &PlansRecord) -> Result<()> {
        Self::PLANS.write(&self.dir, record)
    }
}

/// A job for the libtorch worker: the command word `orchestrate-torch` takes and the JSON file
/// of the job's own fields.
pub enum Job {
    Finetune(FinetuneJob),
    Train(TrainJob),
    Plan(PlanJob),
}

impl Job {
    pub const COMMANDS: &'static str = "finetune|train|plan";

    pub fn command(&self) -> &'static str {
        match self {
            Job::Finetune(_) => "finetune",
            Job::Train(_) => "train",
            Job::Plan(_) => "plan",
        }
    }

    /// The job file's bytes: the job's fields, as the worker reads them back.
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        match self {
            Job::Finetune(j) => serde_json::to_vec_pretty(j),
            Job::Train(j) => serde_json::to_vec_pretty(j),
            Job::Plan(j) => serde_json::to_vec_pretty(j),
        }
    }

    /// The job with every path inside `root` (an absolute folder) written relative to it. The
    /// worker runs in the cache folder, so a job file names the cache's artifacts wherever that
    /// folder lies; what lies outside it (a model folder in the checkout) by its absolute path.
    pub fn relative_to(mut self, root: &Path) -> Job {
        let paths: Vec<&mut PathBuf> = match &mut self {
            Job::Finetune(j) => vec![&mut j.base_model, &mut j.dataset, &mut j.out],
            Job::Train(j) => {
                let mut paths = vec![&mut j.dataset, &mut j.out];
                paths.extend(j.resume.as_mut());
                paths
            }
            Job::Plan(j) => {
                let mut paths = vec![&mut j.model, &mut j.out];
                for f in &mut j.frames {
                    paths.extend([&mut f.depth, &mut f.mask]);
                }
                paths
            }
        };
        for path in paths {
            let absolute = std::path::absolute(&*path).unwrap_or_else(|_| path.clone());
            *path = match absolute.strip_prefix(root) {
                Ok(inside) => inside.to_path_buf(),
                Err(_) => absolute,
            };
        }
        self
    }

    /// The job that a command word and a job file's bytes describe.
    pub fn parse(command: &str, text: &[u8]) -> Result<Job> {
        Ok(match command {
            "finetune" => {
                Job::Finetune(serde_json::from_slice(text).context("not a fine-tune job")?)
            }
            "train" => Job::Train(serde_json::from_slice(text).context("not a training job")?),
            "plan" => Job::Plan(serde_json::from_slice(text).context("not a planning job")?),
            other => anyhow::bail!("unknown job `{other}`, expected {}", Self::COMMANDS),
        })
    }
}

/// Fine-tune the model in `base_model` on the dataset folder `dataset`; write `out/model/` and
/// `out/curves.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinetuneJob {
    pub base_model: PathBuf,
    pub dataset: PathBuf,
    pub base_layer: String,
    pub optimize_base_layers: bool,
    pub train: TrainConfig,
    pub numerics: Numerics,
    pub seed: u64,
    pub out: PathBuf,
    /// Recorded in the model's `model.json` (the dataset's key, say).
    pub provenance: serde_json::Value,
}

/// Train a new network on the dataset folder `dataset`; write `out/model/` and
/// `out/curves.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainJob {
    pub dataset: PathBuf,
    pub architecture: Architecture,
    pub train: TrainConfig,
    pub numerics: Numerics,
    pub seed: u64,
    pub out: PathBuf,
    pub provenance: serde_json::Value,
    /// The output folder of the training this one continues (its model, curves and
    /// optimiser state); none to start from gqcnn's initialisation.
    #[serde(default)]
    pub resume: Option<PathBuf>,
}

impl TrainJob {
    pub fn run(&self, on_progress: &mut dyn FnMut(&Progress)) -> Result<(Curves, Timings)> {
        let data = read_dataset(&self.dataset, self.train.split.as_deref())?;
        let device = resolve(self.numerics.device)?;
        let (mut net, start) = match &self.resume {
            None => (Gqcnn::new(self.architecture.clone(), self.seed)?, None),
            Some(dir) => self.checkpoint(dir, device)?,
        };
        net.to_device(device);
        net.set_numerics(&self.numerics);
        let (Checkpoint { curves, optimizer }, timings) = train(
            &mut net,
            &data,
            &self.train,
            0,
            self.seed,
            start,
            on_progress,
        )?;
        optimizer.save(&TrainedOutput::at(&self.out).optimizer())?;
        let recipe = serde_json::json!({
            "recipe": "train",
            "device": describe(device),
            "numerics": self.numerics,
            "epochs": curves.epochs.len(),
            "samples_seen": curves.samples_seen(),
        });
        save(
            &net,
            &curves,
            &self.out,
            recipe,
            &self.train,
            self.seed,
            &self.provenance,
        )?;
        Ok((curves, timings))
    }
}

impl TrainJob {
    /// The network, curves and optimiser state a previous training left in `dir`.
    fn checkpoint(&self, dir: &Path, device: tch::Device) -> Result<(Gqcnn, Option<Checkpoint>)> {
        let previous = TrainedOutput::at(dir);
        let (net, _) = Gqcnn::load(&previous.model())
            .with_context(|| format!("the training to resume in {}", dir.display()))?;
        anyhow::ensure!(
            net.arch == self.architecture,
            "{}: the training to resume is a {}, this recipe trains a {}",
            dir.display(),
            net.arch.name(),
            self.architecture.name()
        );
        let optimizer = OptimizerState::load(
            &previous.optimizer(),
            self.train.optimizer,
            self.train.momentum,
            self.train.weight_decay,
            device,
        )?;
        let curves = previous.curves()?;
        Ok((net, Some(Checkpoint { curves, optimizer })))
    }
}

/// Writes the model, with the recipe, the training configuration, the seed, the final
/// validation metrics and the job's provenance in `model.json`, and the curves.
fn save(
    net: &Gqcnn,
    curves: &Curves,
    out: &std::path::Path,
    mut recipe: serde_json::Value,
    train: &TrainConfig,
    seed: u64,
    job: &serde_json::Value,
) -> Result<()> {
    recipe["train"] = serde_json::to_value(train)?;
    recipe["seed"] = seed.into();
    recipe["validation"] = serde_json::to_value(curves.epochs.last().map(|e| e.val))?;
    recipe["job"] = job.clone();
    TrainedOutput::at(out).write(net, recipe, curves)
}

impl FinetuneJob {
    pub fn run(&self, on_progress: &mut dyn FnMut(&Progress)) -> Result<(Curves, Timings)> {
        let device = resolve(self.numerics.device)?;
        let (mut net, base_meta) = Gqcnn::load(&self.base_model)
            .with_context(|| format!("base model {}", self.base_model.display()))?;
        net.to_device(device);
        net.set_numerics(&self.numerics);
        let data = read_dataset(&self.dataset, self.train.split.as_deref())?;
        let (curves, timings) = finetune(
            &mut net,
            &self.base_layer,
            self.optimize_base_layers,
            &data,
            &self.train,
            self.seed,
            on_progress,
        )?;
        let recipe = serde_json::json!({
            "recipe": "finetune",
            "device": describe(device),
            "numerics": self.numerics,
            "base_model": base_meta.name,
            "base_provenance": base_meta.provenance,
            "base_layer": self.base_layer,
            "optimize_base_layers": self.optimize_base_layers,
        });
        save(
            &net,
            &curves,
            &self.out,
            recipe,
            &self.train,
            self.seed,
            &self.provenance,
        )?;
        Ok((curves, timings))
    }
}

/// Plan a grasp with the model in `model` on each depth frame; write `out/plans.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanJob {
    pub model: PathBuf,
    pub intrinsics: Intrinsics,
    pub frames: Vec<FrameFiles>,
    /// The crop, in image pixels, the model's training crops were cut at.
    pub crop_size: usize,
    pub policy: PolicySpec,
    /// Always on the CPU: the policy scores a few hundred crops a frame.
    pub numerics: Numerics,
    pub seed: u64,
    pub out: PathBuf,
}

/// A rendered frame: its depth image (`.npz`), the part's mask (PNG, part = 1) and, for the
/// table-normal approach (which needs the table's normal), where the camera was.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameFiles {
    pub index: u64,
    pub depth: PathBuf,
    pub mask: PathBuf,
    /// Only where the approach needs it, so that the other approaches' jobs (written into the
    /// stage's output) stay as they were.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_world_camera: Option<PoseRecord>,
}

/// `plans.json`: every frame's plan, and how many of the policy's mixture fits fell back.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlansRecord {
    /// Rounds, over all frames, whose mixture fell back from the requested fit.
    pub fallbacks: usize,
    pub frames_with_fallbacks: usize,
    pub frames: Vec<FramePlan>,
}

impl PlansRecord {
    pub fn new(frames: Vec<FramePlan>) -> Self {
        let per_frame = |f: &FramePlan| f.plan.as_ref().map_or(0, |p| p.fallbacks.len());
        PlansRecord {
            fallbacks: frames.iter().map(per_frame).sum(),
            frames_with_fallbacks: frames.iter().filter(|f| per_frame(f) > 0).count(),
            frames,
        }
    }
}

/// The plan for one frame, as a planar grasp and as T_camera_grasp (by the policy's
/// `approach`): none when the image offers no antipodal grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramePlan {
    pub frame: u64,
    pub plan: Option<Plan>,
    pub t_camera_grasp: Option<PoseRecord>,
}

impl PlanJob {
    /// Plans frame by frame; `on_frame(plan, done, total, seconds)` after each.
    pub fn run(
        &self,
        on_frame: &mut dyn FnMut(&FramePlan, usize, usize, f64),
    ) -> Result<PlansRecord> {
        let mut planner = Planner::load(
            &self.model,
            &self.numerics,
            self.crop_size,
            self.policy.clone(),
            self.seed,
        )?;
        let mut plans = Vec::with_capacity(self.frames.len());
        for (done, f) in self.frames.iter().enumerate() {
            let start = std::time::Instant::now();
            let (depth, shape) = read_npz::<f32>(&f.depth)?;
            let (mask, mask_shape) = read_gray_png(&f.mask)?;
            if mask_shape != shape {
                anyhow::bail!(
                    "{}: a {:?} mask for a {:?} depth image",
                    f.mask.display(),
                    mask_shape,
                    shape
                );
            }
            let mask: Vec<bool> = mask.iter().map(|&m| m != TABLE_ID).collect();
            let planned = planner
                .plan(&Frame {
                    index: f.index,
                    intrinsics: &self.intrinsics,
                    width: shape[1],
                    height: shape[0],
                    depth: &depth,
                    mask: Some(&mask),
                    t_world_camera: f.t_world_camera.as_ref().map(Pose3::from),
                })
                .with_context(|| format!("frame {}", f.index))?;
            let planned = FramePlan {
                frame: f.index,
                t_camera_grasp: planned.as_ref().map(|(_, t)| PoseRecord::from(t)),
                plan: planned.map(|(p, _)| p),
            };
            on_frame(
                &planned,
                done + 1,
                self.frames.len(),
                start.elapsed().as_secs_f64(),
            );
            plans.push(planned);
        }
        let record = PlansRecord::new(plans);
        PlansOutput::at(&self.out).write(&record)?;
        Ok(record)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_names_the_caches_folders_relative_to_it_and_others_absolutely() {
        let job = Job::Train(TrainJob {
            dataset: "/data/cache/objects/ab/k1/out/dataset".into(),
            architecture: Architecture::default(),
            train: TrainConfig::new(1),
            numerics: Numerics::EXACT,
            seed: 1,
            out: "/data/cache/staging/k2/out".into(),
            provenance: serde_json::Value::Null,
            resume: Some("/elsewhere/chunk/out".into()),
        });
        let Job::Train(job) = job.relative_to(Path::new("/data/cache")) else {
            unreachable!()
        };
        assert_eq!(job.dataset, Path::new("objects/ab/k1/out/dataset"));
        assert_eq!(job.out, Path::new("staging/k2/out"));
        assert_eq!(
            job.resume.as_deref(),
            Some(Path::new("/elsewhere/chunk/out"))
        );
    }
}
