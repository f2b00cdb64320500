//! `finetune`: the base GQCNN fine-tuned on the task dataset, in the libtorch worker.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

use super::build::BuildOutput;
use super::cost::{self, DatasetSize};
use super::model_folder_inputs;
use super::worker::run_job;
use crate::engine::{Context, Declared, Input, Inputs, Produces, Reservation, Stage, Upstream};
use crate::model::TrainConfig;
use crate::model::job::{FinetuneJob, Job, TrainedOutput};
use crate::model::numerics::Numerics;
use crate::spec::FilePath;
use crate::spec::invalid::{Checked, Invalid};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "finetune";

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FinetuneSpec {
    /// A model folder (`model.json` and `weights.safetensors`).
    pub base_model: FilePath,
    /// Layers up to and including this one are kept, the rest re-initialised (gqcnn's
    /// `base_model.output_layer`).
    #[serde(default = "default_base_layer")]
    pub base_layer: String,
    /// Train the kept layers too (gqcnn's `optimize_base_layers`); frozen by default.
    #[serde(default)]
    pub optimize_base_layers: bool,
    pub train: TrainConfig,
}

fn default_base_layer() -> String {
    "conv2_2".to_string()
}

impl FinetuneSpec {
    pub fn validate(&self) -> Checked {
        crate::model::arch::layer_index(&self.base_layer)
            .map_err(|e| Invalid::new("base_layer", format!("{e:#}")))?;
        self.train.validate().map_err(|e| e.within("train"))
    }
}

impl FinetuneSpec {
    /// Its key form: the base model enters by content, as inputs, so where it lies is not a
    /// parameter; the recipe without the device (the numerics class says where it ran).
    fn key_form(&self) -> Json {
        json!({
            "base_layer": self.base_layer,
            "optimize_base_layers": self.optimize_base_layers,
            "train": self.train.recipe(),
        })
    }
}

/// The base model's files, by content.
impl Inputs for FinetuneSpec {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        inputs.extend(model_folder_inputs("base", self.base_model.as_path()));
    }
}

#[derive(Declared)]
pub struct FinetuneStage {
    pub seed: u64,
    pub numerics: Numerics,
    #[key(input, flatten, with = FinetuneSpec::key_form)]
    pub spec: FinetuneSpec,
    /// The dataset it trains on.
    #[key(input)]
    pub dataset: Upstream<BuildOutput>,
    /// The most that dataset can hold, for the estimate (not a parameter: the dataset comes in
    /// as the input).
    #[key(skip)]
    pub size: DatasetSize,
}

impl Produces for FinetuneStage {
    type Output = TrainedOutput;
}

impl Stage for FinetuneStage {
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
        let t = &self.spec.train;
        cost::finetune_seconds(
            self.size,
            t.epochs,
            if t.augment.symmetrize { 4 } else { 1 },
            !self.spec.optimize_base_layers,
        )
    }
    fn version(&self) -> u32 {
        // 2: LRN as a banded 1x1 convolution (the same sums, other last bits).
        // 3: the optimiser's own code, a fresh order each epoch, more in the curves.
        // 4: exact numerics: ISAs and 2 threads pinned, oneDNN's fully connected layers, the class
        //    in the key and in model.json.
        // 5: no timings in the curves (the manifest's `measured`), the job file beside the
        //    output.
        5
    }
    fn outputs(&self) -> Vec<String> {
        TrainedOutput::declared()
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let job = FinetuneJob {
            base_model: self.spec.base_model.as_path().to_path_buf(),
            dataset: ctx.read(&self.dataset)?.dataset(),
            base_layer: self.spec.base_layer.clone(),
            optimize_base_layers: self.spec.optimize_base_layers,
            train: self.spec.train.clone(),
            numerics: self.numerics,
            seed: self.seed,
            out: ctx.out_dir().to_path_buf(),
            provenance: json!({
                "dataset_key": ctx.input_key(self.dataset.role())?.hex(),
                "base_weights_key": ctx.input_key("base.weights")?.hex(),
                "stage_key": ctx.key().hex(),
            }),
        };
        run_job(ctx, Job::Finetune(job))
    }
}

/// What `show` says of a trained model (a fine-tune or a pretraining chunk).
pub fn findings(out: &std::path::Path) -> Result<Vec<String>> {
    trained(&TrainedOutput::at(out))
}

fn trained(out: &TrainedOutput) -> Result<Vec<String>> {
    let curves = out.curves()?;
    let Some(last) = curves.epochs.last() else {
        return Ok(vec!["no epoch recorded".into()]);
    };
    let v = &last.val;
    let auc = v
        .roc_auc
        .map_or("undefined (one class)".to_string(), |a| format!("{a:.3}"));
    Ok(vec![format!(
        "after epoch {} on {} datapoints: validation loss {:.3}, balanced accuracy {:.3}, ROC \
         AUC {auc} ({} validation datapoints)",
        last.epoch, curves.train_size, v.loss, v.balanced_accuracy, curves.val_size
    )])
}
