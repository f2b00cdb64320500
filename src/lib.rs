//! `orchestrate`: task-specific grasp data, GQCNN fine-tuning and robot-task evaluation, from
//! one YAML file, as a content-addressed DAG of cached stages. See ARCHITECTURE.md.

pub mod artifact;
pub mod cli;
pub mod dataset;
pub mod engine;
pub mod evaluate;
pub mod grasp;
pub mod model;
pub mod policy;
pub mod random;
pub mod recording;
pub mod render;
pub mod report;
pub mod robot;
pub mod scene;
pub mod spec;
pub mod stages;
