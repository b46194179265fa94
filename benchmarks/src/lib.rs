//! `kino_benchmarks`: every `kino bench …` harness and the fault helpers, kept out of the library crates (as
//! iceoryx2 keeps its benchmarks) so that nothing the control loop links carries benchmark code. Each module
//! returns a serialisable report; the CLI prints it (one JSON object with `--json`).
//!
//! The process benchmarks start their processes through `kino_launch`'s one child-process launcher.

pub mod bridge;
pub mod control_loop;
pub mod estimator;
pub mod fault;
pub mod foxglove;
pub mod gateway;
pub mod ipc;
pub mod isolation;
pub mod keyframes;
pub mod path;
pub mod perception;
pub mod planner;
pub mod policy;
pub mod recorder;
pub mod recorder_throughput;
pub mod retarget;
pub mod sim;
pub mod stats;
pub mod wbc;
