//! Records every bus topic to MCAP; inspection, recovery, replay and plots of recordings.
//!
//! - [`recorder`]: the recording process ([`recorder::spawn`] for a thread, [`recorder::run`] until a flag,
//!   the `recorder` binary for `kino up`).
//! - [`sink`]: the file's channels: JSON per topic (JSON Schema), the Foxglove SDK's well-known types and
//!   protobuf schemas (through `kino_viz`) for FK transforms, markers and images, and a packed protobuf-wrapped
//!   copy of every bus message for bit-exact replay.
//! - [`read`]: `kino inspect` (also `--recover`), series for `kino plot`; [`replay`]: `kino replay`;
//!   `kino bench recorder` lives in `kino_benchmarks`.
//!
//! The encoding decision and measured figures are in this crate's README.
pub mod codec;
pub mod foxglove;
pub mod plot;
pub mod read;
pub mod recorder;
pub mod replay;
pub mod sink;

pub use recorder::{run, spawn, RecorderConfig, RecorderError, RecorderHandle, RecordingSummary};
