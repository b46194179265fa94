//! Action mapping (policy order → SDK order targets and gains) and the policy-side safety layer.
use kino_robot::{JOINTS, NUM_JOINTS};

use crate::contract::PolicyContract;

/// Damping used when the policy output cannot be trusted: kp 0 and this kd on every joint (the Unitree SDK
/// examples' damping mode).
pub const DAMPING_KD: f32 = 8.0;

/// What the safety layer did to the last mapped action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SafetyStatus {
    #[default]
    Ok,
    /// Some targets were outside the joint limits and were clamped to them (count).
    Clamped(u8),
    /// The policy produced NaN/inf: the output is damping (kp 0, kd [`DAMPING_KD`], target = current q).
    NonFinite,
}

/// Joint command for the 29 joints, SDK order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionOutput {
    pub q_target: [f32; NUM_JOINTS],
    pub kp: [f32; NUM_JOINTS],
    pub kd: [f32; NUM_JOINTS],
    pub status: SafetyStatus,
}

impl Default for ActionOutput {
    fn default() -> Self {
        ActionOutput {
            q_target: [0.0; NUM_JOINTS],
            kp: [0.0; NUM_JOINTS],
            kd: [DAMPING_KD; NUM_JOINTS],
            status: SafetyStatus::Ok,
        }
    }
}

/// `target = default + scale ⊙ clip(action)` for the driven joints (by name → SDK index), configured hold
/// targets/gains for the others, then clamping to the joint limits of the robot table.
#[derive(Debug, Clone)]
pub struct ActionMap {
    sdk: Vec<usize>,
    default_q: Vec<f32>,
    scale: Vec<f32>,
    clip: Option<f32>,
    /// Gains and held targets in SDK order.
    base: ActionOutput,
}

impl ActionMap {
    pub fn new(c: &PolicyContract) -> Self {
        let mut base = ActionOutput::default();
        for (i, &j) in c.joint_sdk.iter().enumerate() {
            base.q_target[j] = c.default_q[i];
            base.kp[j] = c.kp[i];
            base.kd[j] = c.kd[i];
        }
        for h in &c.held {
            base.q_target[h.sdk] = h.q;
            base.kp[h.sdk] = h.kp;
            base.kd[h.sdk] = h.kd;
        }
        ActionMap {
            sdk: c.joint_sdk.clone(),
            default_q: c.default_q.clone(),
            scale: c.action_scale.clone(),
            clip: c.action_clip,
            base,
        }
    }

    /// Targets before the first policy step: default pose for driven joints, hold targets for the rest.
    pub fn default_output(&self) -> ActionOutput {
        self.base
    }

    /// Maps one raw action (policy order). `q` is the current joint position (SDK order) used for damping.
    pub fn map(&self, action: &[f32], q: &[f32; NUM_JOINTS], out: &mut ActionOutput) {
        *out = self.base;
        if action.iter().any(|a| !a.is_finite()) {
            out.q_target = *q;
            out.kp = [0.0; NUM_JOINTS];
            out.kd = [DAMPING_KD; NUM_JOINTS];
            out.status = SafetyStatus::NonFinite;
            return;
        }
        for (i, &j) in self.sdk.iter().enumerate() {
            let a = match self.clip {
                Some(c) => action[i].clamp(-c, c),
                None => action[i],
            };
            out.q_target[j] = self.default_q[i] + self.scale[i] * a;
        }
        let mut clamped = 0u8;
        for (j, t) in out.q_target.iter_mut().enumerate() {
            let (lo, hi) = (JOINTS[j].lower as f32, JOINTS[j].upper as f32);
            if *t < lo || *t > hi {
                *t = t.clamp(lo, hi);
                clamped += 1;
            }
        }
        out.status = if clamped > 0 {
            SafetyStatus::Clamped(clamped)
        } else {
            SafetyStatus::Ok
        };
    }
}
