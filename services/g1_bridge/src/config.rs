//! Bridge configuration (TOML). Every field has a default that is right for the real robot; the Unitree MuJoCo
//! simulator convention is a separate domain on `lo` (see docs/G1_BRINGUP.md).

use crate::remote::Combo;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `mode_machine` of the G1 29-DoF rev 1.0 (unitree_rl_gym g1_description, shared/robots/g1/unitree_hg_idl.md).
pub const G1_29DOF_REV_1_0: u8 = 5;

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    pub bus: BusConfig,
    pub dds: DdsConfig,
    pub safety: SafetyConfig,
    pub rt: RtConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// iceoryx2 bus root shared with control (service names `kino/<root>/v<schema>/<topic>`).
    pub root: String,
    pub node_name: String,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            root: "g1".into(),
            node_name: "g1_bridge".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdsConfig {
    /// DDS domain: 0 on the robot.
    pub domain_id: u32,
    /// Network interface Cyclone binds to (the wired interface on 192.168.123.0/24 for the robot, `lo` for a
    /// simulator). `None` lets Cyclone choose, like the SDK without an interface name.
    pub interface: Option<String>,
    pub lowstate_topic: String,
    pub lowcmd_topic: String,
    /// Torso IMU topic; absent on robots that do not publish it.
    pub secondary_imu_topic: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// The robot this configuration is for; start-up refuses any other `mode_machine`.
    pub expected_mode_machine: u8,
    /// LowState older than this → damping.
    pub lowstate_timeout_ms: f64,
    /// Bus joint command older than this (control dead or silent) → damping. With the default 6 ms and a 2 ms tick
    /// the robot sees damping at most 8 ms after control's last command.
    pub command_timeout_ms: f64,
    /// Damping gain sent to every motor (unitree_rl_gym deploy_real uses kd = 8 with kp = 0).
    pub damping_kd: f32,
    /// Holding all of these remote buttons latches the emergency stop (damping).
    pub estop_buttons: Combo,
    /// After the e-stop buttons are all released, holding all of these clears the latch.
    pub estop_release_buttons: Combo,
    /// Largest accepted position gain, Nm/rad.
    pub kp_max: f32,
    /// Largest accepted velocity gain, Nm·s/rad.
    pub kd_max: f32,
    /// Write the LowState tick and the bus command sequence into `LowCmd_.reserve[0..2]` (diagnostics and latency
    /// measurement). Off for the robot: the firmware's use of the reserve words is undocumented.
    pub trace_in_reserve: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// Period of the fallback timer that keeps LowCmd flowing when no LowState arrives, ms.
    pub period_ms: f64,
    /// SCHED_FIFO priority; 0 leaves the scheduling policy alone.
    pub fifo_priority: i32,
    /// CPU to pin to (the control core's neighbour); `None` leaves affinity alone.
    pub cpu: Option<usize>,
    /// Lock memory (mlockall) so page faults cannot stall the bridge.
    pub mlockall: bool,
}

impl Default for DdsConfig {
    fn default() -> Self {
        Self {
            domain_id: 0,
            interface: None,
            lowstate_topic: "rt/lowstate".into(),
            lowcmd_topic: "rt/lowcmd".into(),
            secondary_imu_topic: "rt/secondary_imu".into(),
        }
    }
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            expected_mode_machine: G1_29DOF_REV_1_0,
            lowstate_timeout_ms: 10.0,
            command_timeout_ms: 6.0,
            damping_kd: 8.0,
            // L2+B: two hands, not pressed by the Unitree firmware's own combinations (L2+R2, L1+A, …).
            estop_buttons: Combo::from_names(&["L2", "B"]).expect("valid names"),
            estop_release_buttons: Combo::from_names(&["L1", "start"]).expect("valid names"),
            kp_max: 500.0,
            kd_max: 50.0,
            trace_in_reserve: false,
        }
    }
}

impl Default for RtConfig {
    fn default() -> Self {
        Self {
            period_ms: 2.0,
            fifo_priority: 0,
            cpu: None,
            mlockall: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("reading {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("parsing {path}: {source}")]
    Parse {
        path: String,
        source: toml::de::Error,
    },
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

impl BridgeConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let cfg: Self = toml::from_str(&text).map_err(|source| ConfigError::Parse {
            path: path.display().to_string(),
            source,
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.safety;
        let positive = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Invalid(format!(
                    "{name} must be a positive number of ms, got {v}"
                )))
            }
        };
        positive(s.lowstate_timeout_ms, "safety.lowstate_timeout_ms")?;
        positive(s.command_timeout_ms, "safety.command_timeout_ms")?;
        positive(self.rt.period_ms, "rt.period_ms")?;
        if !(s.damping_kd.is_finite() && s.damping_kd >= 0.0 && s.damping_kd <= s.kd_max) {
            return Err(ConfigError::Invalid(format!(
                "safety.damping_kd {} must lie in [0, kd_max]",
                s.damping_kd
            )));
        }
        if !(s.kp_max.is_finite() && s.kp_max >= 0.0 && s.kd_max.is_finite() && s.kd_max >= 0.0) {
            return Err(ConfigError::Invalid(
                "safety.kp_max and safety.kd_max must be finite and ≥ 0".into(),
            ));
        }
        if s.estop_buttons == s.estop_release_buttons {
            return Err(ConfigError::Invalid(
                "the e-stop and its release must be different button combinations".into(),
            ));
        }
        ipc_schemas::validate_root(&self.bus.root).map_err(ConfigError::Invalid)?;
        if self.dds.domain_id > 232 {
            // DDSI-RTPS port mapping: port = 7400 + 250·domain must stay below 65536.
            return Err(ConfigError::Invalid(format!(
                "dds.domain_id {} exceeds 232",
                self.dds.domain_id
            )));
        }
        Ok(())
    }
}
