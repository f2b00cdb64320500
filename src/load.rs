//! An experiment file into the DAG of its stage instances: the spec layer reads the file, the
//! [`Pipeline`] turns each variant into stage instances (and a sweep into its aggregates), the
//! engine wires and keys them. What every command that reads an experiment shares.

use std::ops::Range;
use std::path::Path;

use anyhow::{Context as _, Result};

use crate::engine::stage::SweepVariant;
use crate::engine::{Dag, FileHasher, Instance, Pipeline, Store};
use crate::slurm::SlurmSpec;
use crate::spec::{self, BASE_VARIANT, ExperimentFile, Override};

/// An experiment, loaded.
pub struct Loaded {
    /// How many variants its sweep has (1 without one).
    pub variants: usize,
    pub dag: Dag,
    /// Its `executor:` section, for `run --executor slurm`.
    pub executor: SlurmSpec,
}

/// The store, and the experiment's DAG with its files' content keys memoised there.
pub fn open<P: Pipeline>(
    pipeline: &P,
    cache: &Path,
    file: &Path,
    sets: &[Override],
    targets: &[String],
) -> Result<(Store, Loaded)> {
    let store = Store::open(cache)?;
    let files = FileHasher::open(store.file_memo_path());
    let mut loaded = load(pipeline, file, sets, &files)?;
    files.save()?;
    if !targets.is_empty() {
        loaded.dag = loaded
            .dag
            .select(targets)
            .with_context(|| format!("{}", file.display()))?;
    }
    Ok((store, loaded))
}

fn stem(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "experiment".into())
}

/// The prefix of variant `name`'s instance labels: `peg`, `peg-crop-sweep[crop_size=64]`.
pub fn variant_prefix(file: &Path, name: &str) -> String {
    if name == BASE_VARIANT {
        stem(file)
    } else {
        format!("{}[{name}]", stem(file))
    }
}

/// Where a variant's stage groups lie in the staged list: its parts' (none when it is one
/// experiment), then its own (its stages, or those combining its parts, when there are any).
struct Placed<E> {
    /// The prefix of its labels.
    prefix: String,
    parts: Vec<(String, E)>,
    steps: Range<usize>,
    own: Option<usize>,
}

/// A split variant's parts as the pipeline's combining and aggregate stages see them.
fn members<'a, E>(
    parts: &'a [(String, E)],
    staged: &'a [(String, Vec<Instance>)],
    assignments: &'a [(String, serde_json::Value)],
) -> Vec<SweepVariant<'a, E>> {
    parts
        .iter()
        .zip(staged)
        .map(|((_, experiment), (label, stages))| SweepVariant {
            label,
            assignments,
            experiment,
            stages,
            parts: Vec::new(),
        })
        .collect()
}

/// Reads an experiment, expands it and builds its DAG.
pub fn load<P: Pipeline>(
    pipeline: &P,
    file: &Path,
    sets: &[Override],
    files: &FileHasher,
) -> Result<Loaded> {
    let ExperimentFile { variants, executor } =
        spec::load_file::<P::Experiment, SlurmSpec>(file, sets)?;
    let stem = stem(file);
    let locate = |v: &spec::Variant<P::Experiment>, e: anyhow::Error| {
        // A setting out of range: point at it in the file.
        match e.downcast::<spec::Invalid>() {
            Ok(invalid) => {
                let located = spec::locate(&v.tree, &invalid);
                anyhow::Error::new(if v.name == BASE_VARIANT {
                    located
                } else {
                    located.with_note(format!("in sweep variant `{}`", v.name))
                })
            }
            Err(e) if v.name == BASE_VARIANT => e.context(file.display().to_string()),
            Err(e) => e.context(format!("{}: sweep variant `{}`", file.display(), v.name)),
        }
    };
    let mut staged: Vec<(String, Vec<Instance>)> = Vec::new();
    let mut placed: Vec<Placed<P::Experiment>> = Vec::with_capacity(variants.len());
    for v in &variants {
        let prefix = variant_prefix(file, &v.name);
        let parts = pipeline.split(&v.experiment).map_err(|e| locate(v, e))?;
        let first = staged.len();
        for (name, part) in &parts {
            let stages = pipeline
                .stages(part)
                .map_err(|e| locate(v, e.context(format!("step `{name}`"))))?;
            staged.push((format!("{prefix}@{name}"), stages));
        }
        let steps = first..staged.len();
        let own = if parts.is_empty() {
            pipeline.stages(&v.experiment).map_err(|e| locate(v, e))?
        } else {
            let members = members(&parts, &staged[steps.clone()], &v.assignments);
            pipeline
                .combine(&v.experiment, &members)
                .map_err(|e| locate(v, e))?
        };
        let own = (parts.is_empty() || !own.is_empty()).then(|| {
            staged.push((prefix.clone(), own));
            staged.len() - 1
        });
        placed.push(Placed {
            prefix,
            parts,
            steps,
            own,
        });
    }
    let aggregates = if variants.len() > 1 {
        let sweep: Vec<SweepVariant<'_, P::Experiment>> = (variants.iter().zip(&placed))
            .map(|(v, p)| SweepVariant {
                label: &p.prefix,
                assignments: &v.assignments,
                experiment: &v.experiment,
                stages: p.own.map_or(&[][..], |i| &staged[i].1),
                parts: members(&p.parts, &staged[p.steps.clone()], &v.assignments),
            })
            .collect();
        let stages = pipeline
            .aggregates(&sweep)
            .with_context(|| format!("{}: the sweep's aggregates", file.display()))?;
        (!stages.is_empty()).then_some((stem, stages))
    } else {
        None
    };
    let dag = Dag::build(&staged, aggregates.as_ref(), files)
        .with_context(|| format!("{}", file.display()))?;
    Ok(Loaded {
        variants: variants.len(),
        dag,
        executor: executor.unwrap_or_default(),
    })
}
