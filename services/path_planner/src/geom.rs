//! Planar poses and angle arithmetic: the vocabulary's one copy (`ipc_schemas::geom`), under the name this crate's
//! modules use.

pub use ipc_schemas::geom::{angle_diff, mod2pi, wrap_pi, Pose2, Rigid2};
