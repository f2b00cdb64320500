//! Synthetic depth images: cameras, and rasterised depth, masks and previews. The render stage
//! and the grasp projection follow.

pub mod camera;
pub mod depth;
pub mod frames;
pub mod noise;
