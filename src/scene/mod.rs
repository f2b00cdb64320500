//! Scene and geometry: the parts, their mass properties and their resting poses.
//!
//! Frames are named as in the field: `T_a_b` maps coordinates in frame b to frame a, so
//! `t_table_object * p_object = p_table`.

pub mod guard;
pub mod mesh;
pub mod polyhedron;
pub mod procedural;
pub mod solid;
pub mod stable;
pub mod world;

pub use solid::{MassProperties, Part, PoseSpec, Primitive, Solid};
pub use stable::{Resting, StablePose, rest_on_table, stable_poses};
pub use world::{Obstacle, ObstacleSpec, Scene, SceneSpec};
