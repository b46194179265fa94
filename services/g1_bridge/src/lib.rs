//! Unitree G1 bridge over Unitree DDS (rt/lowcmd, rt/lowstate) with hardware safety.
//!
//! - [`codec`]: the `unitree_hg` messages, their CDR wire form, C image and CRC ([`crc`]);
//! - [`safety`]: the pure, tick-driven safety state machine that decides every command sent to the robot;
//! - [`remote`]: the wireless-remote button word (e-stop);
//! - [`config`]: the TOML configuration;
//! - [`dds`]: the Cyclone DDS participant (rt/lowstate, rt/secondary_imu in; rt/lowcmd out);
//! - [`translate`]: LowState → bus RobotState, bus JointCommand → safety targets;
//! - [`bridge`]: the loop tying them together, and the DDS-only echo used by the benchmark.
pub mod bridge;
pub mod codec;
pub mod config;
pub mod crc;
pub mod dds;
pub mod remote;
pub mod safety;
pub mod translate;
