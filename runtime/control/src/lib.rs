//! The 500 Hz control process as a library: controllers, the safety layer, the mode machine and the loop.
//!
//! [`ControlCore::tick`] is a pure, allocation-free function of (time, latest robot state, latest goal, latest
//! object, override) → joint command; [`run_loop`] wraps it with the bus and an absolute-deadline timer.
//! The same core runs in the `control` process, in tests and in in-process benchmarks.
//!
//! Rules (DESIGN §2): the loop reacts only to the **age** of its inputs — state stale → damping; goal stale or
//! absent → keep the last valid goal; output non-finite or out of range → damping. Mode changes are reported
//! through a wait-free ring to a non-real-time thread that logs them.

// Per-joint loops index several parallel 29-element arrays (targets, gains, limits) at once; an index reads
// clearer than zipping five iterators.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod core;
pub mod policy;
pub mod run;
pub mod safety;
pub mod wbc;

pub use config::ControlConfig;
pub use core::{ControlCore, Controller, ControllerFault, ModeEvent, StartPose, TickInput};
pub use run::{run_loop, LoopIo, LoopOptions, LoopReport, LoopStats, Percentiles};
