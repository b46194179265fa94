//! The KINO-layout test policy: an UNTRAINED actor with random weights, generated reproducibly by
//! `tools/gen_kino_test_policy.py` into a cache directory, with the contract written here from the robot table.
//! It has the observation layout of the paper (10-step history) and 29 outputs, so the whole pipeline runs
//! before a trained KINO policy exists; a trained policy with the same contract keys drops in unchanged.
use std::path::{Path, PathBuf};

use serde_json::json;

use kino_policy::{PolicyError, WeightPrecision};

use crate::reference::{generator_script, run_python};

/// Joint order of a policy export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointOrder {
    /// Unitree SDK / MJCF / mjlab order.
    Sdk,
    /// Isaac Lab (PhysX breadth-first) order, as BeyondMimic exports.
    IsaacLab,
}

/// Isaac Lab joint order of the G1 29-DoF (source: `isaaclab_index` column of shared/robots/g1/g1_joints.csv,
/// robots/g1/README.md). Used only to produce test exports in that order; the runtime maps by name.
pub const ISAAC_LAB_ORDER: [&str; 29] = [
    "left_hip_pitch_joint",
    "right_hip_pitch_joint",
    "waist_yaw_joint",
    "left_hip_roll_joint",
    "right_hip_roll_joint",
    "waist_roll_joint",
    "left_hip_yaw_joint",
    "right_hip_yaw_joint",
    "waist_pitch_joint",
    "left_knee_joint",
    "right_knee_joint",
    "left_shoulder_pitch_joint",
    "right_shoulder_pitch_joint",
    "left_ankle_pitch_joint",
    "right_ankle_pitch_joint",
    "left_shoulder_roll_joint",
    "right_shoulder_roll_joint",
    "left_ankle_roll_joint",
    "right_ankle_roll_joint",
    "left_shoulder_yaw_joint",
    "right_shoulder_yaw_joint",
    "left_elbow_joint",
    "right_elbow_joint",
    "left_wrist_roll_joint",
    "right_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "right_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_wrist_yaw_joint",
];

/// The KINO observation of one step (paper eq. 1 and 2), in order: (term, scale).
pub const KINO_TERMS: [(&str, f32); 13] = [
    ("base_lin_vel", 1.0),
    ("base_ang_vel", 0.25),
    ("projected_gravity", 1.0),
    ("joint_pos_rel", 1.0),
    ("joint_vel", 0.05),
    ("object_pos_b", 1.0),
    ("object_quat_b", 1.0),
    ("last_action", 1.0),
    ("goal_root_pos_b", 1.0),
    ("goal_root_quat_b", 1.0),
    ("goal_joint_pos", 1.0),
    ("goal_object_pos_b", 1.0),
    ("goal_object_quat_b", 1.0),
];

/// What to generate.
#[derive(Debug, Clone)]
pub struct KinoTestPolicySpec {
    pub hidden: Vec<usize>,
    pub history: usize,
    pub seed: u64,
    pub order: JointOrder,
    pub precision: WeightPrecision,
}

impl Default for KinoTestPolicySpec {
    /// rsl_rl-sized actor: 1460 → 512 → 256 → 128 → 29, ELU, 10-step history, Isaac Lab order.
    fn default() -> Self {
        KinoTestPolicySpec {
            hidden: vec![512, 256, 128],
            history: 10,
            seed: 0,
            order: JointOrder::IsaacLab,
            precision: WeightPrecision::F32,
        }
    }
}

fn is_joint_term(t: &str) -> bool {
    matches!(
        t,
        "joint_pos_rel" | "joint_pos" | "joint_vel" | "last_action" | "goal_joint_pos"
    )
}

fn term_dim(t: &str) -> usize {
    if is_joint_term(t) {
        29
    } else if t.ends_with("quat_b") {
        4
    } else {
        3
    }
}

impl KinoTestPolicySpec {
    pub fn obs_dim(&self) -> usize {
        KINO_TERMS.iter().map(|(t, _)| term_dim(t)).sum::<usize>() * self.history
    }

    pub fn joint_names(&self) -> Vec<&'static str> {
        match self.order {
            JointOrder::Sdk => kino_robot::JOINTS.iter().map(|j| j.name).collect(),
            JointOrder::IsaacLab => ISAAC_LAB_ORDER.to_vec(),
        }
    }

    pub fn file_stem(&self) -> String {
        let sizes: Vec<String> = self.hidden.iter().map(|h| h.to_string()).collect();
        let order = match self.order {
            JointOrder::Sdk => "sdk",
            JointOrder::IsaacLab => "isaac",
        };
        format!(
            "kino_test_policy_UNTRAINED_{order}_h{}_{}_s{}_{}",
            self.history,
            sizes.join("-"),
            self.seed,
            self.precision.name()
        )
    }

    /// The contract, built from the robot table: BeyondMimic/mjlab gains, default pose and action scale
    /// (0.25 · effort / kp).
    pub fn contract_json(&self) -> serde_json::Value {
        let names = self.joint_names();
        let j = |n: &str| &kino_robot::JOINTS[kino_robot::joint_index(n).expect("table joint")];
        let terms: Vec<_> = KINO_TERMS
            .iter()
            .map(|(t, s)| json!({"name": t, "scale": s}))
            .collect();
        json!({
            "name": self.file_stem(),
            "untrained": true,
            "note": "UNTRAINED: random weights from tools/gen_kino_test_policy.py; exercises the pipeline, does not control a robot",
            "joint_names": names,
            "default_joint_pos": names.iter().map(|n| j(n).default_q).collect::<Vec<_>>(),
            "joint_stiffness": names.iter().map(|n| j(n).servo_kp).collect::<Vec<_>>(),
            "joint_damping": names.iter().map(|n| j(n).servo_kd).collect::<Vec<_>>(),
            "action_scale": names.iter().map(|n| 0.25 * j(n).effort / j(n).servo_kp).collect::<Vec<_>>(),
            "action_clip": null,
            "policy_dt": 0.02,
            "decimation": 10,
            "observation_input": "obs",
            "action_output": "actions",
            "recurrent": [],
            "weight_precision": self.precision.name(),
            "observation": {"history_length": self.history, "terms": terms},
        })
    }

    /// Writes `<stem>.onnx` (generated once per spec) and `<stem>.json` into `dir`; returns the ONNX path.
    pub fn ensure(&self, dir: &Path) -> Result<PathBuf, PolicyError> {
        std::fs::create_dir_all(dir).map_err(|source| PolicyError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let stem = self.file_stem();
        let onnx = dir.join(format!("{stem}.onnx"));
        // Weights do not depend on precision: generate once per (order, sizes, seed) and share the file.
        let weights_stem = stem
            .rsplit_once('_')
            .map(|(a, _)| a.to_string())
            .unwrap_or(stem.clone());
        let weights = dir.join(format!("{weights_stem}.weights.onnx"));
        if !weights.is_file() {
            let mut sizes = vec![self.obs_dim()];
            sizes.extend(&self.hidden);
            sizes.push(29);
            let sizes: Vec<String> = sizes.iter().map(|s| s.to_string()).collect();
            let tmp = dir.join(format!("{weights_stem}.{}.tmp", std::process::id()));
            let script = generator_script();
            let seed = self.seed.to_string();
            let sizes = sizes.join(",");
            let mut args: Vec<std::ffi::OsString> = vec![
                script.into(),
                "mlp".into(),
                "--out".into(),
                tmp.clone().into(),
                "--sizes".into(),
                sizes.into(),
                "--seed".into(),
                seed.into(),
            ];
            if self.order == JointOrder::IsaacLab {
                // The base network is defined in SDK order; the Isaac Lab export permutes it.
                let layout: Vec<_> = KINO_TERMS
                    .iter()
                    .map(|(t, _)| json!([term_dim(t), self.history, is_joint_term(t)]))
                    .collect();
                let perm: Vec<usize> = ISAAC_LAB_ORDER
                    .iter()
                    .map(|n| kino_robot::joint_index(n).expect("table joint"))
                    .collect();
                args.extend([
                    "--layout".into(),
                    json!(layout).to_string().into(),
                    "--perm".into(),
                    json!(perm).to_string().into(),
                ]);
            }
            let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
            run_python(&refs)?;
            std::fs::rename(&tmp, &weights).map_err(|source| PolicyError::Io {
                path: weights.clone(),
                source,
            })?;
        }
        if !onnx.is_file() {
            std::fs::copy(&weights, &onnx).map_err(|source| PolicyError::Io {
                path: onnx.clone(),
                source,
            })?;
        }
        let json_path = dir.join(format!("{stem}.json"));
        let text = serde_json::to_string_pretty(&self.contract_json()).expect("json");
        std::fs::write(&json_path, text).map_err(|source| PolicyError::Io {
            path: json_path,
            source,
        })?;
        Ok(onnx)
    }
}

/// The default cache directory for generated policies (`<workspace>/.cache/kino_policy`, or `KINO_CACHE`).
pub fn cache_dir() -> PathBuf {
    match std::env::var_os("KINO_CACHE") {
        Some(p) => PathBuf::from(p).join("kino_policy"),
        None => crate::reference::workspace_root().join(".cache/kino_policy"),
    }
}
