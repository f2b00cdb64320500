//! `pretrain`: a GQCNN trained from scratch on the corpus, in the libtorch worker, as a chain of
//! epoch chunks: each chunk resumes from the one before (its weights, curves and optimiser
//! state), so that a killed pretraining keeps its finished chunks and `train.epochs: 8` after
//! a run of 4 trains only the last 4.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::corpus::CorpusOutput;
use super::cost::{self, DatasetSize};
use super::worker::run_job;
use crate::dataset::corpus::CorpusSpec;
use crate::engine::{Context, Declared, Produces, Reservation, Stage, Upstream};
use crate::model::job::{Job, TrainJob, TrainedOutput};
use crate::model::numerics::Numerics;
use crate::model::{Architecture, TrainConfig};
use crate::spec::invalid::{Checked, at_least};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "train";

/// `pretrain:`: the corpus and how the base model is trained on it.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PretrainSpec {
    pub corpus: CorpusSpec,
    /// GQCNN-2.0's widths unless given.
    #[serde(default)]
    pub architecture: Architecture,
    /// `epochs` is the length of the whole chain.
    pub train: TrainConfig,
    /// Epochs per stage of the chain (the last may be shorter).
    #[serde(default = "one")]
    pub chunk_epochs: usize,
}

fn one() -> usize {
    1
}

impl PretrainSpec {
    pub fn validate(&self) -> Checked {
        self.corpus.validate().map_err(|e| e.within("corpus"))?;
        self.train.validate().map_err(|e| e.within("train"))?;
        at_least("chunk_epochs", self.chunk_epochs as u64, 1)
    }

    /// The chain's chunks as `(first epoch, epochs)`, in order.
    pub fn chunks(&self) -> Vec<(usize, usize)> {
        let step = self.chunk_epochs.max(1);
        (0..self.train.epochs)
            .step_by(step)
            .map(|first| (first, step.min(self.train.epochs - first)))
            .collect()
    }
}

/// Its key covers its chunk's recipe (`train.epochs` is the chunk's length); the corpus and
/// the chunk it resumes enter as inputs, so a chunk's key covers the whole chain before it.
#[derive(Declared)]
pub struct TrainStage {
    pub seed: u64,
    pub architecture: Architecture,
    pub numerics: Numerics,
    /// This chunk's recipe: `epochs` are its own; the device is not part of it, the numerics
    /// class says where it ran.
    #[key(with = TrainConfig::recipe)]
    pub train: TrainConfig,
    /// The corpus it trains on.
    #[key(input)]
    pub dataset: Upstream<CorpusOutput>,
    /// The chunk it resumes, none for the first.
    #[key(input)]
    pub resume: Option<Upstream<TrainedOutput>>,
    /// The corpus's size as its settings bound it, and the epochs trained before this chunk,
    /// for the estimate.
    #[key(skip)]
    pub corpus: DatasetSize,
    #[key(skip)]
    pub first_epoch: usize,
}

impl Produces for TrainStage {
    type Output = TrainedOutput;
}

impl Stage for TrainStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn threads(&self) -> usize {
        self.numerics.threads
    }
    fn reservation(&self) -> Reservation {
        super::LEARNING
    }
    fn expected_seconds(&self) -> f64 {
        let t = &self.train;
        let before = self.corpus.train * self.first_epoch as f64;
        let samples = t.max_samples.map_or(f64::INFINITY, |b| b as f64 - before);
        let samples = (self.corpus.train * t.epochs as f64).min(samples).max(0.0);
        let val = self.corpus.datapoints - self.corpus.train;
        let curve = t.curve.as_ref().map_or(0.0, |c| {
            (samples / c.every_samples as f64).floor()
                * c.val_datapoints.map_or(val, |n| val.min(n as f64))
        });
        cost::pretrain_seconds(samples, curve + val * t.epochs as f64)
    }
    fn version(&self) -> u32 {
        // 2: LRN as a banded 1x1 convolution (the same sums, other last bits).
        // 3: the optimiser's own code and state (resumable), a fresh order each epoch, the
        //    samples seen and the best threshold in the curves.
        // 4: exact numerics: ISAs and 2 threads pinned, oneDNN's fully connected layers, the class
        //    in the key and in model.json.
        // 5: no timings in the curves (the manifest's `measured`), the job file beside the
        //    output.
        5
    }
    fn outputs(&self) -> Vec<String> {
        TrainedOutput::declared_resumable()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let job = TrainJob {
            dataset: ctx.read(&self.dataset)?.dataset(),
            architecture: self.architecture.clone(),
            train: self.train.clone(),
            numerics: self.numerics,
            seed: self.seed,
            out: ctx.out_dir().to_path_buf(),
            provenance: json!({
                "dataset_key": ctx.input_key(self.dataset.role())?.hex(),
                "stage_key": ctx.key().hex(),
            }),
            // The worker reads the earlier chunk's folder itself.
            resume: match &self.resume {
                Some(r) => Some(ctx.input(r.role())?.to_path_buf()),
                None => None,
            },
        };
        run_job(ctx, Job::Train(job))
    }
}
