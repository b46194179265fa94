//! Keyframe retargeting: box-normalised transform and IK, as a service.
//!
//! - [`transform`]: the paper's box-normalised transform T_{i→*} of end effectors and root.
//! - [`ik`]: whole-body IK on `kino_robot`'s floating-base G1 model — damped least squares with MuJoCo-style
//!   free-joint integration, and the same step as a clarabel QP under joint-limit and step-size constraints.
//! - [`retarget`]: [`Retargeter::retarget`] (typed input/output) and [`Retargeter::handle`] (the bus request →
//!   response, a pure function of the request); the `retarget` binary serves it.
//! - [`bench`], [`plot`]: `kino bench retarget` and `kino retarget --plot`.
//!
//! # Default solver: QP
//! Measured with `kino bench retarget` (reference problem, 20 iterations, same run as mink): DLS and QP reach
//! the same errors and take the same time while no limit is active, because the QP path skips clarabel when the
//! unconstrained step already satisfies the box constraints (then it is the QP optimum). When a limit is active
//! the DLS clamp stalls short of targets that the QP reaches by sliding along the limit (see the
//! `near_limit` test). So the QP is the default: no slower where DLS works, correct where DLS is not.
pub mod bench;
pub mod clip;
pub mod ik;
pub mod plot;
pub mod retarget;
pub mod transform;

/// The vector types of this crate's API.
pub use glam;
pub use ik::{IkError, IkOptions, IkReport, IkSolver, Method, Task, TaskKind, TaskResidual};
pub use retarget::{
    keyframe_pose, request_input, yaw_of, Keyframe, RetargetError, RetargetInput, RetargetOptions,
    RetargetOutput, Retargeter, TASK_NAMES,
};
pub use transform::{BoxError, BoxFrame, BoxTransform};
