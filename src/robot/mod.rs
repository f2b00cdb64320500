//! The Franka Panda: kinematics, analytic IK, collision geometry and the pick-and-place
//! feasibility check modelled on MoveIt Task Constructor's demo.

pub mod collision;
pub mod ik;
pub mod kinematics;
pub mod pick_place;
