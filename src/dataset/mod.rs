//! The Dex-Net 2.0 dataset layer: NumPy files, grasp-centred crops, gqcnn's folder layout, and
//! the task-agnostic corpus for pretraining.

pub mod corpus;
pub mod crop;
pub mod dexnet;
pub mod executed;
pub mod npz;
