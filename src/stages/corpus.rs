//! `corpus`: the task-agnostic Dex-Net 2.0 style dataset a base GQCNN is pretrained on.

use std::path::{Path, PathBuf};

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::artifact::{DatasetFolder, Record};
use crate::dataset::corpus::{CorpusSpec, ObjectRecord, corpus};
use crate::dataset::dexnet::{DatasetStats, ROBUST_FERRARI_CANNY, SplitBy, write_dataset};
use crate::engine::stage::ALL_THREADS;
use crate::engine::{Context, Declared, Input, Inputs, Output, Produces, Reservation, Stage};
use crate::scene::mesh::KeyForm;

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "corpus";

/// The corpus stage's output folder: `corpus.json` and the dataset folder.
pub struct CorpusOutput {
    dir: PathBuf,
}

impl Output for CorpusOutput {
    fn at(dir: &Path) -> Self {
        CorpusOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl CorpusOutput {
    const RECORD: Record<CorpusRecord> =
        Record::new("corpus.json", "a corpus file of the corpus stage");

    /// The objects and what they gave.
    pub fn record(&self) -> Result<CorpusRecord> {
        Self::RECORD.read(&self.dir)
    }

    pub fn dataset(&self) -> PathBuf {
        DatasetFolder::at(&self.dir)
    }
}

/// The corpus as its key covers it. The meshes enter by content, as inputs, so where they lie
/// is not a parameter.
#[derive(Serialize)]
struct SpecKey<'a> {
    #[serde(flatten)]
    spec: &'a CorpusSpec,
    /// Left out when empty, so that corpora without meshes keep their keys.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    meshes: Vec<KeyForm>,
}

fn key_form(spec: &CorpusSpec) -> SpecKey<'_> {
    SpecKey {
        spec,
        meshes: spec.meshes.iter().map(KeyForm::from).collect(),
    }
}

/// Its meshes, by content.
impl Inputs for CorpusSpec {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        for (i, m) in self.meshes.iter().enumerate() {
            inputs.push(Input::file(&format!("mesh.{i}"), m.file.as_path()));
        }
    }
}

#[derive(Declared)]
pub struct CorpusStage {
    pub seed: u64,
    #[key(input, with = key_form)]
    pub spec: CorpusSpec,
}

/// `corpus.json`: the objects and what they gave.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CorpusRecord {
    pub objects: Vec<ObjectRecord>,
    /// `val_groups` are the held-out objects.
    pub dataset: DatasetStats,
}

impl Produces for CorpusStage {
    type Output = CorpusOutput;
}

impl Stage for CorpusStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn threads(&self) -> usize {
        ALL_THREADS
    }
    fn reservation(&self) -> Reservation {
        super::PLANNING
    }
    fn expected_seconds(&self) -> f64 {
        let s = &self.spec;
        super::cost::corpus_seconds(s.total_objects(), s.stable_poses, s.images_per_pose)
    }
    fn version(&self) -> u32 {
        1
    }
    fn outputs(&self) -> Vec<String> {
        vec![CorpusOutput::RECORD.declared(), DatasetFolder::declared()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let total = self.spec.total_objects() as u64;
        let progress = &*ctx;
        let (points, objects) = corpus(&self.spec, self.seed, &|done| {
            progress.progress(done as u64, total)
        })?;
        let dataset = write_dataset(
            &DatasetFolder::at(ctx.out_dir()),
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
        CorpusOutput::RECORD.write(ctx.out_dir(), &record)
    }
}
