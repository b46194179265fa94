//! The project's own G1 29-DoF description: joint table, kinematic tree, FK and Jacobians.
pub mod joints;

pub use joints::{default_pose, joint_index, joint_names, Joint, JOINTS, NUM_JOINTS};
