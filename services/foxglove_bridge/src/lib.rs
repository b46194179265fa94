//! `kino_foxglove`: the live Foxglove view of a running robot.
//!
//! The `foxglove_bridge` process (added by `kino up --foxglove`, `kino demo --foxglove`, `kino replay
//! --foxglove`) reads the bus off the loop, like the recorder, and serves it through the official Foxglove SDK's
//! WebSocket server (subprotocol `foxglove.sdk.v1`, the SDK 0.30 name of `foxglove.websocket.v1`; default
//! `127.0.0.1:8765`):
//!
//! - [`bridge`]: bus → bounded drop-oldest queue → the SDK's well-known messages (`kino_viz`) on the channels
//!   `/tf`, `/goal/tf`, `/joint_states`, `/joint_command`, `/markers`, `/camera/image` (third-person),
//!   `/camera/head/image` (the head camera, in frame `d435_link`), `/control/status`, `/log`,
//!   `/robot_description`, `/foxglove_bridge/stats`;
//! - [`outbox`]: the per-client bounded, drop-oldest, counted queues in front of the SDK's server;
//! - [`client`]: a small blocking client of the protocol, for the tests and `kino bench foxglove`;
//! - [`feed`]: a synthetic camera on the bus, for the same.
//!
//! The layout for the Foxglove app is `services/foxglove_bridge/layout/kino.json`.
pub mod bridge;
pub mod client;
pub mod feed;
pub mod outbox;

pub use bridge::{Bridge, BridgeConfig, BridgeError, BridgeStats, Rates};
pub use outbox::{OutboxCounts, OutboxLimits};

/// The address served when none is given (the Foxglove app's default connection).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
