//! Jobs a worker process runs: plain data in, files out, so that the orchestrator can hand
//! libtorch work to `orchestrate-torch` without loading libtorch itself.

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::arch::Architecture;
use super::net::{Gqcnn, META_FILE, WEIGHTS_FILE};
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
        let recipe = serde_json::json!({ "recipe": "train" });
        save(
            &net,
            curves,
            &self.out,
            recipe,
            &self.train,
            self.seed,
            &self.provenance,
        )
    }
}

/// The files a training job writes, relative to its output folder.
pub fn outputs() -> Vec<String> {
    vec![
        format!("{MODEL_DIR}/{META_FILE}"),
        format!("{MODEL_DIR}/{WEIGHTS_FILE}"),
        CURVES_FILE.to_string(),
    ]
}

/// Writes the model, with the recipe, the training configuration, the seed, the final
/// validation metrics and the job's provenance in `model.json`, and the curves.
fn save(
    net: &Gqcnn,
    curves: Curves,
    out: &std::path::Path,
    mut recipe: serde_json::Value,
    train: &TrainConfig,
    seed: u64,
    job: &serde_json::Value,
) -> Result<Curves> {
    recipe["train"] = serde_json::to_value(train)?;
    recipe["seed"] = seed.into();
    recipe["validation"] = serde_json::to_value(curves.epochs.last().map(|e| e.val))?;
    recipe["job"] = job.clone();
    net.save(&out.join(MODEL_DIR), recipe)?;
    std::fs::write(out.join(CURVES_FILE), serde_json::to_vec_pretty(&curves)?)?;
    Ok(curves)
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
        let recipe = serde_json::json!({
            "recipe": "finetune",
            "base_model": base_meta.name,
            "base_provenance": base_meta.provenance,
            "base_layer": self.base_layer,
            "optimize_base_layers": self.optimize_base_layers,
        });
        save(
            &net,
            curves,
            &self.out,
            recipe,
            &self.train,
            self.seed,
            &self.provenance,
        )
    }
}
