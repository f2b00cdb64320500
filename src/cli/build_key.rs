//! `build-key FILE KEY`: builds one stage instance into the cache; what a Slurm job runs.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};

use super::Global;
use crate::engine::{self, Dag, Pipeline, Store};

/// Builds the stage instance of `file` whose key is `key`, with `threads` threads.
pub(super) fn build_key<P: Pipeline>(
    pipeline: &P,
    global: &Global,
    file: &Path,
    key: &str,
    threads: usize,
) -> Result<ExitCode> {
    let (store, loaded) = global.open(pipeline, file, &[])?;
    let dag = loaded.dag;
    let i = dag
        .graph
        .node_indices()
        .find(|&i| dag.task(i).key.hex() == key)
        .with_context(|| {
            format!(
                "{}: no stage instance has the key {key} (did the experiment, its files or the \
                 --set options change since the job was submitted?)",
                file.display()
            )
        })?;
    let task = dag.task(i);
    let absent = absent_inputs(&dag, &store, i);
    if !absent.is_empty() {
        bail!(
            "{}: its inputs {} are not built",
            task.label(),
            absent.join(", ")
        );
    }
    match engine::build::build_one(&dag, &store, i, threads, &engine::Quiet) {
        engine::Outcome::Failed { error, log } => {
            eprintln!("failed  {}: {error}", task.label());
            if let Some(log) = log {
                eprintln!("log:    {}", log.display());
            }
            Ok(ExitCode::from(1))
        }
        _ => {
            eprintln!("built   {} ({})", task.label(), task.key);
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The labels of task `i`'s inputs that are not in the store.
pub(super) fn absent_inputs<'d>(
    dag: &'d Dag,
    store: &Store,
    i: petgraph::graph::NodeIndex,
) -> Vec<&'d str> {
    dag.task(i)
        .inputs
        .iter()
        .filter_map(|input| match input.from {
            engine::dag::InputFrom::Task(g) if !store.contains(&dag.task(g).key) => {
                Some(dag.task(g).label())
            }
            _ => None,
        })
        .collect()
}
