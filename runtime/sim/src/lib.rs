//! Robot backends for development. This crate holds the **kinematic plant**: a plant for testing the planning stack
//! and the control loop's plumbing — not physics. Each joint is a second-order system driven by the PD law of the
//! joint command (clamped to the G1's effort limits, as its motor drivers do); the floating base is moved
//! kinematically toward the goal's root pose at walking speed; an object attaches to the hands when a manipulation
//! keyframe holding it is reached and detaches when a keyframe without it is reached.
//!
//! MuJoCo physics lives in `kino_sim_mujoco`; the `sim` process runs either backend on the bus. [`walk`] puts a
//! walking policy in the loop with the MuJoCo plant, in process and lockstep (`kino sim walk`, `kino bench sim`).

// Per-joint loops index several parallel 29-element arrays (targets, gains, limits) at once; an index reads
// clearer than zipping five iterators.
#![allow(clippy::needless_range_loop)]

pub mod mujoco;
pub mod plant;
pub mod process;
pub mod walk;

pub use plant::{CommandCheck, KinematicPlant, PlantConfig};
