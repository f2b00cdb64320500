//! `pretrain`: a GQCNN trained from scratch on the corpus, in the libtorch worker.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

use super::to_params;
use super::worker::run_job;
use crate::artifact::DatasetFolder;
use crate::dataset::corpus::CorpusSpec;
use crate::engine::stage::ALL_THREADS;
use crate::engine::{Context, Input, Stage};
use crate::model::job::{TrainJob, TrainedOutput};
use crate::model::{Architecture, TrainConfig};

/// `pretrain:`: the corpus and how the base model is trained on it.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainSpec {
    pub corpus: CorpusSpec,
    /// GQCNN-2.0's widths unless given.
    #[serde(default)]
    pub architecture: Architecture,
    pub train: TrainConfig,
}

/// What a pretrain stage's key covers; the corpus enters as an input.
#[derive(Serialize)]
struct Params<'a> {
    seed: u64,
    architecture: &'a Architecture,
    train: &'a TrainConfig,
}

pub struct TrainStage {
    pub seed: u64,
    pub architecture: Architecture,
    pub train: TrainConfig,
    /// The corpus stage instance whose dataset it trains on.
    pub dataset_task: String,
}

impl Stage for TrainStage {
    fn kind(&self) -> &'static str {
        "train"
    }
    fn threads(&self) -> usize {
        ALL_THREADS
    }
    fn expected_seconds(&self) -> f64 {
        // About 100 samples/s on 2 cores, some 100,000 per epoch of the shipped recipe.
        1000.0 * self.train.epochs as f64
    }
    fn version(&self) -> u32 {
        // 2: LRN as a banded 1x1 convolution (the same sums, other last bits).
        2
    }
    fn params(&self) -> Json {
        to_params(&Params {
            seed: self.seed,
            architecture: &self.architecture,
            train: &self.train,
        })
    }
    fn inputs(&self) -> Vec<Input> {
        vec![Input::task("dataset", &self.dataset_task)]
    }
    fn outputs(&self) -> Vec<String> {
        TrainedOutput::declared()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let job = TrainJob {
            dataset: DatasetFolder::at(ctx.input("dataset")?),
            architecture: self.architecture.clone(),
            train: self.train.clone(),
            seed: self.seed,
            out: ctx.out_dir().to_path_buf(),
            provenance: json!({
                "dataset_key": ctx.input_key("dataset")?.hex(),
                "stage_key": ctx.key().hex(),
            }),
        };
        run_job(ctx, "train", &job)
    }
}
