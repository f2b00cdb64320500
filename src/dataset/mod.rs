//! The Dex-Net 2.0 dataset layer: NumPy files for now; the build stage's crops and layout follow.

pub mod crop;
pub mod dexnet;
pub mod npz;
