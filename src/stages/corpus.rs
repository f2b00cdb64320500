//! `corpus`: the task-agnostic Dex-Net 2.0 style dataset a base GQCNN is pretrained on.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

use super::build::DATASET_DIR;
use crate::dataset::corpus::{CorpusSpec, ObjectRecord, corpus};
use crate::dataset::dexnet::{DatasetStats, ROBUST_FERRARI_CANNY, SplitBy, write_dataset};
use crate::engine::{Context, Input, Stage};

pub const CORPUS_OUTPUT: &str = "corpus.json";

pub struct CorpusStage {
    pub seed: u64,
    pub spec: CorpusSpec,
}

/// `corpus.json`: the objects and what they gave.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CorpusRecord {
    pub objects: Vec<ObjectRecord>,
    /// `val_groups` are the held-out objects.
    pub dataset: DatasetStats,
}

impl Stage for CorpusStage {
    fn kind(&self) -> &'static str {
        "corpus"
    }
    fn version(&self) -> u32 {
        1
    }
    fn params(&self) -> Json {
        // Meshes enter by content, as inputs; where they lie is not a parameter.
        let mut spec = serde_json::to_value(&self.spec).expect("plain data serializes");
        // `get_mut`, not indexing: indexing would add `meshes: null` and change every key.
        let meshes = spec.get_mut("meshes").and_then(Json::as_array_mut);
        for mesh in meshes.into_iter().flatten() {
            if let Some(m) = mesh.as_object_mut() {
                m.remove("file");
            }
        }
        json!({ "seed": self.seed, "spec": spec })
    }
    fn inputs(&self) -> Vec<Input> {
        self.spec
            .meshes
            .iter()
            .enumerate()
            .map(|(i, m)| Input::file(&format!("mesh.{i}"), m.file.as_path()))
            .collect()
    }
    fn outputs(&self) -> Vec<String> {
        vec![
            CORPUS_OUTPUT.to_string(),
            format!("{DATASET_DIR}/config.json"),
        ]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let total = self.spec.total_objects() as u64;
        let progress = &*ctx;
        let (points, objects) = corpus(&self.spec, self.seed, 2, &|done| {
            progress.progress(done as u64, total)
        })?;
        let dataset = write_dataset(
            &ctx.out_dir().join(DATASET_DIR),
            &points,
            ROBUST_FERRARI_CANNY,
            SplitBy::Object,
            self.seed,
            self.spec.val_fraction,
        )?;
        let record = CorpusRecord { objects, dataset };
        ctx.log(format!(
            "{} objects, {} datapoints, {:.1}% positive, {} / {} train / val",
            record.objects.len(),
            record.dataset.datapoints,
            100.0 * record.dataset.positive_rate,
            record.dataset.train,
            record.dataset.val
        ));
        std::fs::write(
            ctx.out_dir().join(CORPUS_OUTPUT),
            serde_json::to_vec_pretty(&record)?,
        )?;
        Ok(())
    }
}
