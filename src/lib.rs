//! `orchestrate`: task-specific grasp data, GQCNN fine-tuning and robot-task evaluation, from
//! one YAML file, as a content-addressed DAG of cached stages. See ARCHITECTURE.md.

pub mod artifact;
mod cli;
pub mod dataset;
pub mod dynamics;
pub use orchestrate_engine as engine;
pub mod evaluate;
pub mod grasp;
pub mod load;
pub mod model;
pub mod numerics;
pub mod policy;
pub mod random;
pub mod recording;
pub mod render;
pub mod report;
pub mod robot;
pub mod scene;
pub mod service;
pub mod slurm;
pub mod spec;
pub mod stages;
pub mod stats;

/// The command line, with a pipeline's stages: what `main` runs (with [`stages::AssemblyPipeline`]), and
/// what the engine's tests and benches run with stages of their own.
pub use cli::main_with;
