//! The paper's pipeline: the typed experiment and the stage adapters that turn it into tasks.
//!
//! Each stage (sample, label, render, build, finetune, evaluate) is a thin adapter between
//! the engine and one domain module; they arrive one issue at a time. Until the first lands,
//! an experiment validates (`orchestrate check`) and plans to an empty graph.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::engine::{Named, Pipeline};

/// An experiment file as the paper's pipeline reads it.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// What the experiment is for, in a sentence.
    #[serde(default)]
    pub description: Option<String>,
    /// Every random choice of every stage is derived from this seed.
    pub seed: u64,
}

pub struct Paper;

impl Pipeline for Paper {
    type Experiment = Experiment;

    fn stages(&self, _experiment: &Experiment) -> Result<Vec<Named>> {
        Ok(Vec::new())
    }
}
