//! Jobs a worker process runs: plain data in, files out, so that the orchestrator can hand
//! libtorch work to `orchestrate-torch` without loading libtorch itself.

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::arch::Architecture;
use super::net::Gqcnn;
use super::train::{Curves, Progress, TrainConfig, finetune, train};
use crate::dataset::dexnet::read_dataset;

pub const MODEL_DIR: &str = "model";
pub const CURVES_FILE: &str = "curves.json";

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
    pub seed: u64,
    pub out: PathBuf,
    pub provenance: serde_json::Value,
}

impl TrainJob {
    pub fn run(&self, on_progress: &mut dyn FnMut(&Progress)) -> Result<Curves> {
        let data = read_dataset(&self.dataset, self.train.split.as_deref())?;
        let mut net = Gqcnn::new(self.architecture.clone(), self.seed)?;
        let curves = train(&mut net, &data, &self.train, 0, self.seed, on_progress)?;
        let provenance = serde_json::json!({
            "recipe": "train",
            "train": self.train,
            "seed": self.seed,
            "validation": curves.epochs.last().map(|e| e.val),
            "job": self.provenance,
        });
        save(&net, &curves, &self.out, provenance)?;
        Ok(curves)
    }
}

fn save(
    net: &Gqcnn,
    curves: &Curves,
    out: &std::path::Path,
    provenance: serde_json::Value,
) -> Result<()> {
    net.save(&out.join(MODEL_DIR), provenance)?;
    std::fs::write(out.join(CURVES_FILE), serde_json::to_vec_pretty(curves)?)?;
    Ok(())
}

impl FinetuneJob {
    pub fn run(&self, on_progress: &mut dyn FnMut(&Progress)) -> Result<Curves> {
        let (mut net, base_meta) = Gqcnn::load(&self.base_model)
            .with_context(|| format!("base model {}", self.base_model.display()))?;
        let data = read_dataset(&self.dataset, self.train.split.as_deref())?;
        let curves = finetune(
            &mut net,
            &self.base_layer,
            self.optimize_base_layers,
            &data,
            &self.train,
            self.seed,
            on_progress,
        )?;
        let provenance = serde_json::json!({
            "recipe": "finetune",
            "base_model": base_meta.name,
            "base_provenance": base_meta.provenance,
            "base_layer": self.base_layer,
            "optimize_base_layers": self.optimize_base_layers,
            "train": self.train,
            "seed": self.seed,
            "validation": curves.epochs.last().map(|e| e.val),
            "job": self.provenance,
        });
        save(&net, &curves, &self.out, provenance)?;
        Ok(curves)
    }
}
