//! `kino_launch`: the orchestration layer under the `kino` CLI.
//!
//! - [`spec`]: launch files, the [`spec::ProcessKind`]s, plan loading and validation;
//! - [`child`]: the one child-process launcher (spawn with CPU set and nice value, SIGTERM / SIGKILL through
//!   `nix`, unique bus roots), used by the supervisor, the demo, the benchmarks and the multi-process tests;
//! - [`supervise`]: the supervisor (restart with backoff, the control-death override, shutdown);
//! - [`recording`]: the recorder added to a launch file;
//! - [`foxglove`]: the live Foxglove view added to a launch file, or started beside a replay;
//! - [`scenario`] and [`demo`]: backend × task × planner → a launch file, run under the supervisor;
//! - [`report`]: the processes' reports and the demo's summary as typed structs;
//! - [`eval`]: trial layouts, trials, the success-rate map;
//! - [`chaos`]: tasks under a seeded SIGKILL of non-control processes, against a run without;
//! - [`bus_walk`]: MuJoCo `sim` driven by `control` over the bus to a goal pose;
//! - [`author`]: the authoring of the shipped G1 keyframe library;
//! - [`video`]: the demo's video, rendered from its recording.

pub mod author;
pub mod bus_walk;
pub mod chaos;
pub mod child;
pub mod demo;
pub mod eval;
pub mod foxglove;
pub mod recording;
pub mod report;
pub mod scenario;
pub mod spec;
pub mod supervise;
pub mod video;

pub use child::{Launch, Output};
pub use spec::{bin_dir, LaunchFile, Plan, PlanError, ProcessKind, ProcessSpec};
pub use supervise::UpOptions;
