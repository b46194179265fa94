//! The whole-body keyframe controller (WBC) of the manipulation stages.
//!
//! No trained keyframe-conditioned policy exists yet, so the stages that move the object (pick, lift, place,
//! release, stand) are realised by a model-based controller in the control process's controller slot, as in
//! GR00T's decoupled whole-body control (a balance layer under IK-driven arms) and Unitree's arm-SDK split:
//!
//! - [`model::WholeBody`]: the robot model evaluated at a configuration: centre of mass and its Jacobian, frame
//!   Jacobians, and **contact-consistent gravity compensation** — the joint torques that hold the robot (and a
//!   held object) statically when both feet carry the weight (the floating-base rows balanced by the minimum-norm
//!   pair of foot wrenches);
//! - [`ik::TaskIk`]: one damped weighted-least-squares step per tick over the 35 velocities of a reference
//!   configuration: feet fixed where they stand (6-D each), centre of mass over the middle of the support,
//!   pelvis height with a hard lower bound, pelvis and torso orientation, hand points and hand directions, a
//!   plane the knees stay behind (an inequality, active when violated), and a posture regulariser;
//! - [`grasp`]: the object's frame as seen from the robot (which faces the hands press), the grasp points a few
//!   centimetres inside the faces, so the joint PD error produces the squeeze;
//! - [`controller::KeyframeController`]: keyframe goals → min-jerk task trajectories → IK → joint targets, PD
//!   gains and feed-forward torques (gravity, the held object's weight and moment, the squeeze force), with a
//!   centre-of-mass balance correction from the measured state.
//!
//! Everything is sized at construction; [`controller::KeyframeController::tick`] allocates nothing.
//!
//! Facts behind the numbers (gains, grasp geometry, timings) were measured in MuJoCo 3.17 with the 29-DoF G1
//! (`shared/robots/g1/g1_mjlab_nomesh.xml`) and are given where they are used.

pub mod controller;
pub mod grasp;
pub mod ik;
pub mod model;

pub use controller::{KeyframeController, Stage, WbcCommand, WbcConfig, WbcInput, WbcStatus};
pub use grasp::GraspFrame;
pub use ik::{TaskIk, TaskTargets};
pub use model::{WholeBody, NV};

/// Errors of building the controller.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WbcError {
    #[error("robot model: {0}")]
    Model(#[from] kino_robot::ModelError),
    #[error("robot model has {got} velocities; the whole-body controller is sized for the 29-DoF G1 ({NV})")]
    Size { got: usize },
    #[error("configuration: {0}")]
    Config(String),
}
