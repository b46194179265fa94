//! MuJoCo physics backend for the G1 (sim-to-sim), through mujoco-rs 7.0.0 (MuJoCo 3.17.0).
//!
//! - [`MujocoPlant`]: a scene with a G1, stepped at the physics rate with the motor drivers' PD law; publishes
//!   [`ipc_schemas::RobotState`] and takes [`ipc_schemas::JointCommand`], independent of the bus.
//! - [`RobotConfig`]: armature and per-joint hold gains (what the MJCF does not say about the real robot).
//! - [`Camera`]: offscreen third-person RGB (EGL, Mesa software rendering).
//! - [`Pacer`]: real-time pacing; lockstep needs none (one step per command).
//!
//! The walking policy in the loop with this plant (`walk::Walker`) is `kino_sim::walk`: this crate does not
//! depend on the policy runtime.
pub mod camera;
pub mod config;
mod error;
pub mod pacing;
pub mod plant;
pub mod replay;
pub mod scene;

pub use camera::{Camera, CameraConfig, CameraView};
pub use config::{Armature, Hold, RobotConfig};
pub use error::SimError;
pub use pacing::{Mode, Pacer};
pub use plant::{Contacts, Layout, MujocoPlant, PlantOptions};
pub use scene::{scenes_dir, SceneSpec};

/// The MuJoCo version the library was loaded with at run time (e.g. "3.17.0").
pub fn mujoco_version() -> &'static str {
    mujoco_rs::mujoco_version()
}
