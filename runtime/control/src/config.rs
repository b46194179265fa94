//! Control configuration (TOML), validated at start-up.

use ipc_schemas::NUM_JOINTS;
use kino_robot::JOINTS;

/// Configuration of the control process. Every field has a documented default.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Damping gain kd (N·m·s/rad) per joint in damping mode; `None` uses the joint table's hold kd.
    pub damping_kd: Option<f64>,
    /// Stand-up: time to interpolate from the measured pose to the default pose, s.
    pub standup_seconds: f64,
    /// Start standing up as soon as a fresh state arrives (otherwise stay in damping until told).
    pub auto_standup: bool,
    /// Robot state older than this → damping, ms.
    pub state_stale_ms: f64,
    /// A stale period no longer than this resumes the previous mode (hold pose / policy) from the measured pose
    /// when the state is fresh again; a longer one stands up again from scratch, ms.
    pub resume_window_ms: f64,
    /// Hold-pose interpolation speed toward the goal's joint targets, rad/s.
    pub hold_speed_rad_s: f64,
    /// Safety layer: largest change of a joint target between two ticks, expressed as rad/s.
    pub max_target_rate_rad_s: f64,
    /// Safety layer: upper bounds of the gains the backend may be sent.
    pub max_kp: f64,
    pub max_kd: f64,
    /// Per-joint hold gains overrides, `[[joint_name, kp, kd], ...]`; others use the joint table's hold gains.
    pub hold_gains: Vec<(String, f64, f64)>,
    /// Control status publication rate, Hz.
    pub status_rate_hz: f64,
    /// Stationary detection: joint speed and base speed thresholds, and the time they must hold.
    pub stationary_joint_speed: f64,
    pub stationary_base_speed: f64,
    pub stationary_seconds: f64,
    /// Fall detection: a base (pelvis IMU) tilt from upright beyond this, held for `fall_seconds`, while holding a
    /// pose or running the policy is a fall → damping, latched, deg. 60° is the walking study's fall criterion
    /// (`runtime/sim/src/walk.rs`); the largest tilt measured in the physics box task is well below it.
    pub fall_tilt_deg: f64,
    pub fall_seconds: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            rate_hz: 500.0,
            damping_kd: None,
            standup_seconds: 2.0,
            auto_standup: true,
            state_stale_ms: 20.0,
            resume_window_ms: 500.0,
            hold_speed_rad_s: 1.5,
            max_target_rate_rad_s: 30.0,
            max_kp: 500.0,
            max_kd: 50.0,
            hold_gains: Vec::new(),
            status_rate_hz: 50.0,
            stationary_joint_speed: 0.1,
            stationary_base_speed: 0.05,
            stationary_seconds: 0.3,
            fall_tilt_deg: 60.0,
            fall_seconds: 0.1,
        }
    }
}

/// A configuration error, naming the key.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    #[error("control config: {key} = {value} is out of range ({expected})")]
    OutOfRange {
        key: &'static str,
        value: f64,
        expected: &'static str,
    },
    // The name as given (quoted, not escaped): the message must contain what the file says.
    #[error("control config: hold_gains names unknown joint \"{0}\"")]
    UnknownJoint(String),
    #[error("control config: cannot parse {path}: {detail}")]
    Parse { path: String, detail: String },
}

/// The configuration resolved into per-joint arrays (computed once at start-up).
#[derive(Debug, Clone)]
pub struct Resolved {
    pub period_ns: u64,
    pub dt: f32,
    pub damping_kd: [f32; NUM_JOINTS],
    pub hold_kp: [f32; NUM_JOINTS],
    pub hold_kd: [f32; NUM_JOINTS],
    pub default_q: [f32; NUM_JOINTS],
    pub lower: [f32; NUM_JOINTS],
    pub upper: [f32; NUM_JOINTS],
    pub effort: [f32; NUM_JOINTS],
    pub max_step: f32,
    pub hold_step: f32,
    pub standup_ticks: u64,
    pub state_stale_ns: u64,
    pub resume_window_ticks: u64,
    pub status_every: u64,
    pub stationary_ticks: u64,
    pub max_kp: f32,
    pub max_kd: f32,
    pub stationary_joint_speed: f32,
    pub stationary_base_speed: f32,
    pub auto_standup: bool,
    /// cos of the fall tilt: the pelvis z axis's world z component below it is a tilt beyond the limit.
    pub fall_cos_tilt: f32,
    pub fall_ticks: u64,
}

impl ControlConfig {
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.into(),
            detail: e.to_string(),
        })
    }

    pub fn resolve(&self) -> Result<Resolved, ConfigError> {
        let range = |key, value: f64, lo: f64, hi: f64, expected| {
            if value.is_finite() && value >= lo && value <= hi {
                Ok(())
            } else {
                Err(ConfigError::OutOfRange {
                    key,
                    value,
                    expected,
                })
            }
        };
        range("rate_hz", self.rate_hz, 50.0, 2000.0, "50..=2000")?;
        range(
            "standup_seconds",
            self.standup_seconds,
            0.1,
            30.0,
            "0.1..=30",
        )?;
        range(
            "state_stale_ms",
            self.state_stale_ms,
            1.0,
            1000.0,
            "1..=1000",
        )?;
        range(
            "resume_window_ms",
            self.resume_window_ms,
            0.0,
            5000.0,
            "0..=5000",
        )?;
        range(
            "hold_speed_rad_s",
            self.hold_speed_rad_s,
            0.01,
            20.0,
            "0.01..=20",
        )?;
        range(
            "max_target_rate_rad_s",
            self.max_target_rate_rad_s,
            0.1,
            200.0,
            "0.1..=200",
        )?;
        range("max_kp", self.max_kp, 0.0, 2000.0, "0..=2000")?;
        range("max_kd", self.max_kd, 0.0, 200.0, "0..=200")?;
        range(
            "status_rate_hz",
            self.status_rate_hz,
            1.0,
            self.rate_hz,
            "1..=rate_hz",
        )?;
        range(
            "stationary_seconds",
            self.stationary_seconds,
            0.0,
            10.0,
            "0..=10",
        )?;
        // Compared against measured speeds every tick: a NaN would make the robot never stationary.
        range(
            "stationary_joint_speed",
            self.stationary_joint_speed,
            0.0,
            100.0,
            "0..=100",
        )?;
        range(
            "stationary_base_speed",
            self.stationary_base_speed,
            0.0,
            100.0,
            "0..=100",
        )?;
        range("fall_tilt_deg", self.fall_tilt_deg, 20.0, 90.0, "20..=90")?;
        range("fall_seconds", self.fall_seconds, 0.0, 2.0, "0..=2")?;
        if let Some(kd) = self.damping_kd {
            range("damping_kd", kd, 0.0, self.max_kd, "0..=max_kd")?;
        }
        let mut r = Resolved {
            period_ns: (1e9 / self.rate_hz).round() as u64,
            dt: (1.0 / self.rate_hz) as f32,
            damping_kd: [0.0; NUM_JOINTS],
            hold_kp: [0.0; NUM_JOINTS],
            hold_kd: [0.0; NUM_JOINTS],
            default_q: [0.0; NUM_JOINTS],
            lower: [0.0; NUM_JOINTS],
            upper: [0.0; NUM_JOINTS],
            effort: [0.0; NUM_JOINTS],
            max_step: (self.max_target_rate_rad_s / self.rate_hz) as f32,
            hold_step: (self.hold_speed_rad_s / self.rate_hz) as f32,
            standup_ticks: (self.standup_seconds * self.rate_hz).round() as u64,
            state_stale_ns: (self.state_stale_ms * 1e6) as u64,
            resume_window_ticks: (self.resume_window_ms * self.rate_hz / 1000.0).round() as u64,
            status_every: (self.rate_hz / self.status_rate_hz).round().max(1.0) as u64,
            stationary_ticks: (self.stationary_seconds * self.rate_hz).round() as u64,
            max_kp: self.max_kp as f32,
            max_kd: self.max_kd as f32,
            stationary_joint_speed: self.stationary_joint_speed as f32,
            stationary_base_speed: self.stationary_base_speed as f32,
            auto_standup: self.auto_standup,
            fall_cos_tilt: self.fall_tilt_deg.to_radians().cos() as f32,
            fall_ticks: (self.fall_seconds * self.rate_hz).round().max(1.0) as u64,
        };
        for (i, j) in JOINTS.iter().enumerate() {
            r.damping_kd[i] = self.damping_kd.unwrap_or(j.hold_kd) as f32;
            r.hold_kp[i] = j.hold_kp as f32;
            r.hold_kd[i] = j.hold_kd as f32;
            r.default_q[i] = j.default_q as f32;
            r.lower[i] = j.lower as f32;
            r.upper[i] = j.upper as f32;
            r.effort[i] = j.effort as f32;
        }
        for (name, kp, kd) in &self.hold_gains {
            let i = kino_robot::joint_index(name)
                .ok_or_else(|| ConfigError::UnknownJoint(name.clone()))?;
            range("hold_gains.kp", *kp, 0.0, self.max_kp, "0..=max_kp")?;
            range("hold_gains.kd", *kd, 0.0, self.max_kd, "0..=max_kd")?;
            r.hold_kp[i] = *kp as f32;
            r.hold_kd[i] = *kd as f32;
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_configuration_resolves_to_a_2_ms_period() {
        let r = ControlConfig::default().resolve().unwrap();
        assert_eq!(r.period_ns, 2_000_000);
        assert_eq!(r.standup_ticks, 1000);
    }

    #[test]
    fn an_unknown_joint_in_hold_gains_is_refused_by_name() {
        let cfg = ControlConfig {
            hold_gains: vec![("tail_joint".into(), 10.0, 1.0)],
            ..Default::default()
        };
        assert_eq!(
            cfg.resolve().unwrap_err(),
            ConfigError::UnknownJoint("tail_joint".into())
        );
    }

    #[test]
    fn unknown_keys_in_the_toml_are_refused() {
        let e = ControlConfig::from_toml("rate_hz = 500\nrat_hz = 3\n", "c.toml").unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
    }

    #[test]
    fn a_nan_rate_is_refused_naming_the_key() {
        let cfg = ControlConfig {
            rate_hz: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            cfg.resolve(),
            Err(ConfigError::OutOfRange { key: "rate_hz", .. })
        ));
    }
}
