//! Keyframe retargeting: box-normalised transform and IK, as a service.
//!
//! - [`transform`]: the paper's box-normalised transform T_{i→*} of end effectors and root.
//! - [`ik`]: whole-body IK on `kino_robot`'s floating-base G1 model — damped least squares with MuJoCo-style
//!   free-joint integration, and the same step as a clarabel QP under joint-limit and step-size constraints.
//! - [`retarget`]: [`Retargeter::retarget`] (typed input/output) and [`Retargeter::handle`] (the bus request →
//!   response, a pure function of the request); the `retarget` binary serves it.
//! - [`plot`]: `kino retarget --plot` (`kino bench retarget` lives in `kino_benchmarks`).
//!
//! # Default solver: QP
//! Measured with `kino bench retarget --json` (reference problem, 20 iterations, 100 trials, dev profile on the
//! shared 2-core build machine under load, mink in the same run): DLS p50 0.273 ms, QP p50 0.274 ms, mink p50
//! 11.4 ms; final errors DLS = QP = 0.13 mm, mink 1.29 mm (its pelvis, pulled by its posture task). The two
//! take the same time because the QP path skips clarabel when the unconstrained step already satisfies the box
//! constraints (it then is the QP optimum; `qp_solves_per_run` was 0 here). So the QP costs nothing where no
//! limit is active, and where one is it enforces joint and step limits exactly as constraints instead of the DLS
//! clamping heuristic; hence it is the default. Both reach ≥ 99 % of random whole-body targets within 1 mm
//! (tests/ik.rs, with restarts).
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
