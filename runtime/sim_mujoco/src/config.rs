//! Robot configuration of a scene: what the MJCF does not say about the real G1 and that the simulation needs.
//!
//! Facts behind the defaults (shared/policies/g1_locomotion/sim2sim_29dof.json):
//! - explicit PD at dt 0.002 is numerically unstable without joint armature (kd·dt/M_ii ≫ 2 on ankle-roll and
//!   wrist-roll); mjlab's reflected rotor inertia is the value that restores stability ([`Armature::JointTable`]);
//! - the real robot's soft waist hold (kp 300, kd 3) degrades walking of a policy trained with a rigid upper body;
//!   waist kd 15 restores near-reference walking ([`RobotConfig::with_stiff_waist`]).
use crate::SimError;
use kino_robot::{JOINTS, NUM_JOINTS};
use serde::Deserialize;
use std::path::Path;

/// Where joint armature comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Armature {
    /// Keep the MJCF's values (the 12-DoF reference model carries armature 0.01 on every joint).
    #[default]
    Model,
    /// Overwrite every G1 joint found with the joint table's reflected inertia (mjlab `g1_constants.py`).
    JointTable,
}

/// Hold gains and target of one joint: what the backend applies before the first command, and what a driver
/// uses for joints a policy does not drive (the real robot's deploy configuration holds them by PD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    pub kp: f64,
    pub kd: f64,
    pub q: f64,
}

/// Per-robot settings of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotConfig {
    pub armature: Armature,
    /// SDK order.
    pub hold: [Hold; NUM_JOINTS],
    /// Motor-driver torque clamp, N·m, SDK order.
    pub effort_limit: [f64; NUM_JOINTS],
    /// Free-joint root body.
    pub root_body: String,
    /// Site of the pelvis IMU (falls back to the root body frame when the model has none).
    pub imu_site: String,
    /// Site of the torso IMU (optional).
    pub torso_imu_site: String,
    /// Foot bodies, left then right.
    pub foot_bodies: [String; 2],
    /// Body of the manipulated object, when the scene has one.
    pub object_body: String,
}

impl Default for RobotConfig {
    /// The real G1: deploy_real hold gains (unitree_rl_gym `deploy_real/configs/g1.yaml`) at q = 0, URDF effort
    /// limits, armature as in the model.
    fn default() -> Self {
        let mut hold = [Hold {
            kp: 0.0,
            kd: 0.0,
            q: 0.0,
        }; NUM_JOINTS];
        let mut effort_limit = [0.0; NUM_JOINTS];
        for (i, j) in JOINTS.iter().enumerate() {
            hold[i] = Hold {
                kp: j.hold_kp,
                kd: j.hold_kd,
                q: 0.0,
            };
            effort_limit[i] = j.effort;
        }
        RobotConfig {
            armature: Armature::Model,
            hold,
            effort_limit,
            root_body: "pelvis".into(),
            imu_site: "imu_in_pelvis".into(),
            torso_imu_site: "imu_in_torso".into(),
            foot_bodies: [
                "left_ankle_roll_link".into(),
                "right_ankle_roll_link".into(),
            ],
            object_body: "box".into(),
        }
    }
}

/// TOML form of [`RobotConfig`]; every field optional (defaults as above).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotConfigFile {
    armature: Option<Armature>,
    root_body: Option<String>,
    imu_site: Option<String>,
    torso_imu_site: Option<String>,
    foot_bodies: Option<[String; 2]>,
    object_body: Option<String>,
    #[serde(default)]
    hold: Vec<HoldOverride>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HoldOverride {
    /// Joint-name fragments; every G1 joint whose name contains one of them is changed.
    joints: Vec<String>,
    kp: Option<f64>,
    kd: Option<f64>,
    q: Option<f64>,
}

impl RobotConfig {
    /// Parse a robot configuration from TOML text (see `scenes/*.toml`).
    pub fn from_toml(text: &str) -> Result<Self, SimError> {
        let f: RobotConfigFile =
            toml::from_str(text).map_err(|e| SimError::Config(e.to_string()))?;
        let mut c = RobotConfig::default();
        if let Some(a) = f.armature {
            c.armature = a;
        }
        if let Some(v) = f.root_body {
            c.root_body = v;
        }
        if let Some(v) = f.imu_site {
            c.imu_site = v;
        }
        if let Some(v) = f.torso_imu_site {
            c.torso_imu_site = v;
        }
        if let Some(v) = f.foot_bodies {
            c.foot_bodies = v;
        }
        if let Some(v) = f.object_body {
            c.object_body = v;
        }
        for h in &f.hold {
            for pat in &h.joints {
                c.set_hold(pat, h.kp, h.kd, h.q)?;
            }
        }
        Ok(c)
    }

    /// Read a TOML robot configuration file.
    pub fn from_file(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.into(),
            source,
        })?;
        Self::from_toml(&text)
    }

    /// The configuration that walks the 12-DoF policy on the 29-DoF G1 near the reference: mjlab armature and
    /// waist kd 15 (kp unchanged).
    pub fn with_stiff_waist(mut self) -> Self {
        self.armature = Armature::JointTable;
        self.set_hold("waist", None, Some(15.0), None)
            .expect("the joint table has waist joints");
        self
    }

    /// Change the hold gains/target of every G1 joint whose name contains `pattern`. Errors if none matches.
    pub fn set_hold(
        &mut self,
        pattern: &str,
        kp: Option<f64>,
        kd: Option<f64>,
        q: Option<f64>,
    ) -> Result<(), SimError> {
        let mut hit = false;
        for (i, j) in JOINTS.iter().enumerate() {
            if j.name.contains(pattern) {
                hit = true;
                let h = &mut self.hold[i];
                if let Some(v) = kp {
                    h.kp = v;
                }
                if let Some(v) = kd {
                    h.kd = v;
                }
                if let Some(v) = q {
                    h.q = v;
                }
            }
        }
        if !hit {
            return Err(SimError::UnknownJoint(pattern.into()));
        }
        let bad = self.hold.iter().any(|h| {
            !(h.kp.is_finite() && h.kd.is_finite() && h.q.is_finite()) || h.kp < 0.0 || h.kd < 0.0
        });
        if bad {
            return Err(SimError::Config(format!(
                "hold gains for `{pattern}` must be finite and non-negative"
            )));
        }
        Ok(())
    }

    /// Apply a command-line hold-gain list: `PATTERN=KP/KD[,PATTERN=KP/KD…]`, where KP or KD may be left empty to
    /// keep the current value (`waist=/15` sets waist kd 15).
    pub fn apply_hold_spec(&mut self, spec: &str) -> Result<(), SimError> {
        let overrides = kino_robot::spec::parse_gain_overrides(spec)
            .map_err(|e| SimError::Config(e.to_string()))?;
        for o in overrides {
            self.set_hold(&o.pattern, o.kp, o.kd, None)?;
        }
        Ok(())
    }
}
