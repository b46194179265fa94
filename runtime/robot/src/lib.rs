//! The project's own G1 29-DoF description: joint table, kinematic tree, FK and Jacobians.
//!
//! # Model API
//! - [`Description`]: the compact TOML description (bodies with revolute joints, origins, axes, limits, effort
//!   and velocity limits, masses; sites). [`Description::g1`] is the shipped G1 (`data/g1_29dof.toml`, written
//!   by the `urdf_to_description` tool from the Unitree URDF plus mjlab's sole and palm sites).
//! - [`Model`]: built from a description (or straight from a URDF with [`Model::from_urdf`]).
//!   `qpos` = root position, root quaternion (w, x, y, z), 29 joint angles in SDK order (MuJoCo's layout);
//!   velocities = root linear velocity (world), root angular velocity (body frame), 29 joint rates.
//! - [`Model::forward`] fills a preallocated [`Kinematics`] (world pose of every body and site);
//!   [`Model::jacobian`] / [`Model::jacobian_point`] give the position and orientation Jacobians with respect to
//!   the free joint and the joints; [`Model::integrate`] is MuJoCo's `mj_integratePos`. None of them allocate.
//! - [`G1Frames`]: indices of the frames IK needs (pelvis, torso_link, soles, palms).
//!
//! ```
//! use kino_robot::{Model, G1Frames};
//! let model = Model::g1();
//! let frames = G1Frames::new(&model).unwrap();
//! let mut kin = model.kinematics();
//! let mut qpos = model.qpos_zero();
//! qpos[2] = 0.76;
//! qpos[7..].copy_from_slice(&kino_robot::default_pose());
//! model.forward(&qpos, &mut kin);
//! let (left_sole, _) = model.frame_pose(&kin, frames.left_foot);
//! assert!(left_sole.z.abs() < 0.01); // knees-bent stance: the sole is at the floor
//! ```
pub mod description;
pub mod guard;
pub mod head_camera;
pub mod joints;
pub mod model;
pub mod spec;

pub use description::{
    g1_extra_sites, BodyDesc, Description, DescriptionError, JointDesc, SiteDesc, G1_29DOF_TOML,
};
pub use joints::{default_pose, joint_index, joint_names, Joint, JOINTS, NUM_JOINTS};
pub use model::{
    quat_exp, quat_wxyz, rot_log, wxyz_of, Body, Frame, Kinematics, Model, ModelError,
    RevoluteJoint, Site,
};

/// The frames of the G1 that IK and keyframes use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct G1Frames {
    pub pelvis: Frame,
    pub torso: Frame,
    pub left_foot: Frame,
    pub right_foot: Frame,
    pub left_palm: Frame,
    pub right_palm: Frame,
}

impl G1Frames {
    pub fn new(model: &Model) -> Result<G1Frames, ModelError> {
        Ok(G1Frames {
            pelvis: model.frame("pelvis")?,
            torso: model.frame("torso_link")?,
            left_foot: model.frame("left_foot")?,
            right_foot: model.frame("right_foot")?,
            left_palm: model.frame("left_palm")?,
            right_palm: model.frame("right_palm")?,
        })
    }
}
