//! Grasps on a part: analytic quality (force closure, Ferrari-Canny) for now; the antipodal
//! sampler and the pick/place correspondence follow.

pub mod close;
pub mod correspond;
pub mod gripper;
pub mod hull6;
pub mod order;
pub mod quality;
pub mod record;
pub mod sampler;
pub mod top_down;

pub use quality::{Contact, ContactModel, ferrari_canny_l1, force_closure};
