//! What a training records as it goes: progress, per-epoch records, learning-curve points,
//! and the checkpoint it resumes from.

use serde::{Deserialize, Serialize};

use super::metrics::Metrics;
use super::optim::OptimizerState;

/// What a progress bar shows while training.
#[derive(Clone, Debug)]
pub struct Progress {
    pub epoch: usize,
    pub epochs: usize,
    pub step: usize,
    pub steps: usize,
    pub loss: f64,
    pub samples_per_s: f64,
}

impl Progress {
    /// The line a progress bar and a stage's log show: the batch it is at, so that two updates
    /// within an epoch do not read as the same epoch with two losses.
    pub fn status(&self) -> String {
        format!(
            "epoch {}/{}, batch {}/{}: batch loss {:.4}, {:.0} samples/s",
            self.epoch, self.epochs, self.step, self.steps, self.loss, self.samples_per_s
        )
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    pub epoch: usize,
    pub learning_rate: f64,
    pub train_loss: f64,
    /// Training samples seen since the start, this epoch's included.
    #[serde(default)]
    pub samples_seen: usize,
    pub val: Metrics,
}

/// A point of the learning curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub samples_seen: usize,
    /// Mean training loss since the previous point (none at the start).
    pub train_loss: Option<f64>,
    pub val: Metrics,
}

/// The training curves, as the report reads them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Curves {
    pub train_size: usize,
    pub val_size: usize,
    pub frozen_layers: Vec<String>,
    pub epochs: Vec<EpochRecord>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<CurvePoint>,
}

impl Curves {
    pub fn samples_seen(&self) -> usize {
        self.epochs.last().map_or(0, |e| e.samples_seen)
    }
}

/// How fast a training ran: not part of its output, whose bytes its key alone determines, but
/// of its trace (the worker reports it, the stage's manifest keeps it as `measured`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Seconds spent computing the frozen layers' outputs once.
    pub frozen_seconds: f64,
    /// Training samples per second in each epoch this run trained, learning-curve points left
    /// out.
    pub samples_per_s: Vec<f64>,
}

/// Where a training stands after a completed epoch: its curves (whose epochs say how far it
/// got) and the optimiser's state; the network's weights travel separately, as a model.
#[derive(Debug)]
pub struct Checkpoint {
    pub curves: Curves,
    pub optimizer: OptimizerState,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_progress_line_names_its_batch_within_the_epoch() {
        let p = Progress {
            epoch: 1,
            epochs: 1,
            step: 37,
            steps: 92,
            loss: 0.04519,
            samples_per_s: 3104.4,
        };
        assert_eq!(
            p.status(),
            "epoch 1/1, batch 37/92: batch loss 0.0452, 3104 samples/s"
        );
    }
}
