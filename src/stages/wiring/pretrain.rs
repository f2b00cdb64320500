//! A pretraining experiment's stages: the corpus, then the training in chunks of epochs, each
//! resuming the one before, the last under the name `pretrain`.

use anyhow::{Context as _, Result};

use super::names;
use crate::engine::Instance;
use crate::stages::cost::DatasetSize;
use crate::stages::{CorpusStage, Experiment, PretrainSpec, TrainStage};

/// The corpus and the training chunks.
pub(super) fn stages(e: &Experiment, p: &PretrainSpec) -> Result<Vec<Instance>> {
    let mut stages = Vec::new();
    let (instance, corpus) = Instance::produced(
        names::CORPUS,
        CorpusStage {
            seed: e.seed,
            spec: p.corpus.clone(),
        },
    );
    stages.push(instance);
    let c = &p.corpus;
    let corpus_size = DatasetSize::of_corpus(
        c.total_objects(),
        c.stable_poses,
        c.grasps_per_pose,
        c.images_per_pose,
        c.val_fraction,
    );
    let chunks = p.chunks();
    let mut resume = None;
    for (i, &(first, epochs)) in chunks.iter().enumerate() {
        let name = if i + 1 == chunks.len() {
            names::PRETRAIN.to_string()
        } else {
            names::pretrain_chunk(first + epochs)
        };
        let mut train = p.train.clone();
        train.epochs = epochs;
        let (instance, chunk) = Instance::produced(
            name,
            TrainStage {
                seed: e.seed,
                architecture: p.architecture.clone(),
                numerics: train.numerics().context("pretrain.train")?,
                train,
                dataset: corpus.as_input("dataset"),
                resume: resume.take(),
                corpus: corpus_size,
                first_epoch: first,
            },
        );
        stages.push(instance);
        resume = Some(chunk.as_input("resume"));
    }
    Ok(stages)
}
