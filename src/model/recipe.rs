//! A training recipe as an experiment file writes it (`finetune.train`, `pretrain.train`):
//! gqcnn's settings and their checks.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::device::DeviceSetting;
use super::numerics::{Mode, Numerics};
use super::optim::Optimizer;
use crate::render::noise::{Correlated, NoiseSpec};
use crate::spec::invalid::{Checked, at_least, expect, non_negative, positive};

/// gqcnn's learning rate: `base_lr * rate ^ floor(samples seen / (every_epochs * train size))`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Decay {
    pub rate: f64,
    pub every_epochs: f64,
}

impl Default for Decay {
    fn default() -> Self {
        Decay {
            rate: 0.95,
            every_epochs: 0.66,
        }
    }
}

/// gqcnn's distortions of the training crops; each can be switched off.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Augmentation {
    /// With probability 1/2 each: a half-turn, a left-right flip, an up-down flip.
    #[serde(default = "yes")]
    pub symmetrize: bool,
    /// Multiplicative Gamma(shape, 1/shape) noise (gqcnn: 1000).
    #[serde(default)]
    pub gamma_shape: Option<f64>,
    /// Correlated Gaussian-process noise (gqcnn: sigma 0.005, rate 0.5, grid factor 4).
    #[serde(default)]
    pub correlated: Option<Correlated>,
}

fn yes() -> bool {
    true
}

impl Default for Augmentation {
    fn default() -> Self {
        Augmentation {
            symmetrize: true,
            gamma_shape: None,
            correlated: None,
        }
    }
}

impl Augmentation {
    pub(super) fn noise(&self) -> Option<NoiseSpec> {
        (self.gamma_shape.is_some() || self.correlated.is_some()).then(|| NoiseSpec {
            gamma_shape: self.gamma_shape,
            correlated: self.correlated.clone(),
            ..NoiseSpec::default()
        })
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub epochs: usize,
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    #[serde(default = "default_lr")]
    pub base_lr: f64,
    #[serde(default = "default_momentum")]
    pub momentum: f64,
    #[serde(default)]
    pub decay: Decay,
    /// L2 regularisation of every weight and bias.
    #[serde(default = "default_l2")]
    pub weight_decay: f64,
    /// Weight of the positive class in the loss (1: unweighted).
    #[serde(default = "default_positive_weight")]
    pub positive_weight: f64,
    #[serde(default)]
    pub augment: Augmentation,
    /// The split folder of the dataset (the only one when absent).
    #[serde(default)]
    pub split: Option<String>,
    // The settings below are left out of the key while they keep their defaults, so that the
    // recipes written before them keep their keys.
    #[serde(default, skip_serializing_if = "is_default")]
    pub optimizer: Optimizer,
    #[serde(default, skip_serializing_if = "is_default")]
    pub batches: Batches,
    /// Stop after this many training samples in all, mid-epoch if need be: a fixed budget, as
    /// the learning curves compare recipes on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_samples: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curve: Option<CurveSpec>,
    /// Where the worker trains; not part of the recipe (see [`TrainConfig::recipe`]): the
    /// stage's numerics class says where it ran.
    #[serde(default, skip_serializing_if = "is_default")]
    pub device: DeviceSetting,
    /// Exact (bit for bit the same weights on any machine, the default) or fast; the stage's
    /// key covers the class it resolves to (`model::numerics`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub numerics: Mode,
}

fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

/// How the datapoints of an epoch are drawn.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Batches {
    /// Every training datapoint once, in a fresh random order (gqcnn's).
    #[default]
    Shuffled,
    /// Negatives and positives in turn, each class in its own random order and the rarer one
    /// repeated, so that every batch is half positive; an epoch is still as many samples as
    /// the split has.
    Balanced,
}

/// Held-out metrics every `every_samples` training samples (and before the first), on at most
/// `val_datapoints` of the validation split taken evenly through it: the learning curve.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CurveSpec {
    pub every_samples: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_datapoints: Option<usize>,
}

fn default_batch() -> usize {
    64
}
fn default_lr() -> f64 {
    0.01
}
fn default_momentum() -> f64 {
    0.9
}
fn default_l2() -> f64 {
    0.0005
}
fn default_positive_weight() -> f64 {
    1.0
}

impl TrainConfig {
    pub fn new(epochs: usize) -> Self {
        TrainConfig {
            epochs,
            batch_size: default_batch(),
            base_lr: default_lr(),
            momentum: default_momentum(),
            decay: Decay::default(),
            weight_decay: default_l2(),
            positive_weight: default_positive_weight(),
            augment: Augmentation::default(),
            split: None,
            optimizer: Optimizer::default(),
            batches: Batches::default(),
            max_samples: None,
            curve: None,
            device: DeviceSetting::default(),
            numerics: Mode::default(),
        }
    }

    /// The numerics class this training runs under on this machine.
    pub fn numerics(&self) -> Result<Numerics> {
        Numerics::resolve(self.numerics, self.device)
    }

    /// What a stage's key covers: everything but the device, since the same recipe on another
    /// device is the same training.
    pub fn recipe(&self) -> TrainConfig {
        TrainConfig {
            device: DeviceSetting::default(),
            ..self.clone()
        }
    }

    /// The learning rate after `samples` training samples.
    pub fn learning_rate(&self, samples: usize, train_size: usize) -> f64 {
        let period = self.decay.every_epochs * train_size as f64;
        let steps = if period > 0.0 {
            (samples as f64 / period).floor()
        } else {
            0.0
        };
        self.base_lr * self.decay.rate.powf(steps)
    }

    /// Each setting in its range, named by its key under the training settings.
    pub fn validate(&self) -> Checked {
        at_least("epochs", self.epochs as u64, 1)?;
        at_least("batch_size", self.batch_size as u64, 1)?;
        positive("base_lr", self.base_lr)?;
        expect("momentum", (0.0..1.0).contains(&self.momentum), || {
            format!("must be in [0, 1), got {}", self.momentum)
        })?;
        expect(
            "decay.rate",
            self.decay.rate > 0.0 && self.decay.rate <= 1.0,
            || format!("must be in (0, 1], got {}", self.decay.rate),
        )?;
        positive("decay.every_epochs", self.decay.every_epochs)?;
        non_negative("weight_decay", self.weight_decay)?;
        positive("positive_weight", self.positive_weight)?;
        if let Some(shape) = self.augment.gamma_shape {
            positive("augment.gamma_shape", shape)?;
        }
        if let Some(c) = &self.augment.correlated {
            c.validate().map_err(|e| e.within("augment.correlated"))?;
        }
        if let Some(m) = self.max_samples {
            at_least("max_samples", m as u64, 1)?;
        }
        expect(
            "device",
            !(self.device == DeviceSetting::Cuda && self.numerics == Mode::Exact),
            || {
                "cuda needs `numerics: fast`: exact numerics run on the CPU, since a GPU's sums \
                 are not a CPU's to the last bit"
                    .to_string()
            },
        )?;
        if let Some(c) = &self.curve {
            at_least("curve.every_samples", c.every_samples as u64, 1)?;
            if let Some(v) = c.val_datapoints {
                at_least("curve.val_datapoints", v as u64, 1)?;
            }
        }
        Ok(())
    }
}
