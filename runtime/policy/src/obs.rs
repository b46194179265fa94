//! Observation builder: the terms a policy's contract declares, scaled and clipped, with per-term ring-buffer
//! history. Layout is term-major, oldest sample first within each term (Isaac Lab / mjlab
//! `flatten_history_dim`); after a reset the first sample fills the whole history (Isaac Lab's circular buffer).
//! World-frame goal and object poses are converted to the current base frame on every build.
use kino_robot::NUM_JOINTS;

use crate::contract::{LegPhase, PolicyContract, TermKind, TermSpec};

/// A keyframe goal in the world frame (quaternions w, x, y, z; joints in SDK order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalInput {
    pub root_pos: [f32; 3],
    pub root_quat: [f32; 4],
    pub q: [f32; NUM_JOINTS],
    pub object_pos: [f32; 3],
    pub object_quat: [f32; 4],
    pub has_object: bool,
}

impl Default for GoalInput {
    fn default() -> Self {
        GoalInput {
            root_pos: [0.0; 3],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            q: [0.0; NUM_JOINTS],
            object_pos: [0.0; 3],
            object_quat: [1.0, 0.0, 0.0, 0.0],
            has_object: false,
        }
    }
}

/// Everything an observation can be built from, as the control loop holds it each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservationInput {
    /// Base linear velocity, body frame, m/s.
    pub base_lin_vel: [f32; 3],
    /// Base angular velocity, body frame, rad/s.
    pub base_ang_vel: [f32; 3],
    /// Gravity direction in the body frame (see [`projected_gravity`]).
    pub projected_gravity: [f32; 3],
    /// IMU orientation, wxyz.
    pub imu_quat: [f32; 4],
    /// Joint positions / velocities, SDK order.
    pub q: [f32; NUM_JOINTS],
    pub dq: [f32; NUM_JOINTS],
    /// Root (pelvis) pose estimate, world frame; defines the base frame.
    pub root_pos: [f32; 3],
    pub root_quat: [f32; 4],
    /// Observed object pose, world frame, and whether it is valid.
    pub object_pos: [f32; 3],
    pub object_quat: [f32; 4],
    pub object_valid: bool,
    pub goal: GoalInput,
    /// Velocity command (vx, vy, wz).
    pub velocity_command: [f32; 3],
    /// Seconds since the controller started (gait clock).
    pub time_s: f64,
}

impl Default for ObservationInput {
    fn default() -> Self {
        ObservationInput {
            base_lin_vel: [0.0; 3],
            base_ang_vel: [0.0; 3],
            projected_gravity: [0.0, 0.0, -1.0],
            imu_quat: [1.0, 0.0, 0.0, 0.0],
            q: [0.0; NUM_JOINTS],
            dq: [0.0; NUM_JOINTS],
            root_pos: [0.0; 3],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            object_pos: [0.0; 3],
            object_quat: [1.0, 0.0, 0.0, 0.0],
            object_valid: false,
            goal: GoalInput::default(),
            velocity_command: [0.0; 3],
            time_s: 0.0,
        }
    }
}

/// Gravity unit vector in the body frame from an orientation quaternion wxyz (computed in f64):
/// `(2(wy − zx), −2(zy + wx), 1 − 2(w² + z²))`, i.e. R(q)ᵀ·(0, 0, −1).
pub fn projected_gravity(q: [f32; 4]) -> [f32; 3] {
    let [w, x, y, z] = q.map(f64::from);
    [
        (2.0 * (w * y - z * x)) as f32,
        (-2.0 * (z * y + w * x)) as f32,
        (1.0 - 2.0 * (w * w + z * z)) as f32,
    ]
}

fn qconj(q: [f64; 4]) -> [f64; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn qnorm(q: [f32; 4]) -> [f64; 4] {
    let q = q.map(f64::from);
    let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    if n > 0.0 {
        q.map(|v| v / n)
    } else {
        [1.0, 0.0, 0.0, 0.0]
    }
}

/// Rotates v by the inverse of unit quaternion q: R(q)ᵀ v.
fn rot_inv(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let r = qmul(qmul(qconj(q), [0.0, v[0], v[1], v[2]]), q);
    [r[1], r[2], r[3]]
}

/// Position of `p` (world) in the frame (root_pos, root_quat).
pub fn to_base_pos(root_pos: [f32; 3], root_quat: [f32; 4], p: [f32; 3]) -> [f32; 3] {
    let d = [0, 1, 2].map(|i| p[i] as f64 - root_pos[i] as f64);
    rot_inv(qnorm(root_quat), d).map(|v| v as f32)
}

/// Orientation `q` (world) relative to the base: conj(root) ⊗ q, sign chosen so that w ≥ 0.
pub fn to_base_quat(root_quat: [f32; 4], q: [f32; 4]) -> [f32; 4] {
    let r = qmul(qconj(qnorm(root_quat)), qnorm(q));
    let s = if r[0] < 0.0 { -1.0 } else { 1.0 };
    r.map(|v| (v * s) as f32)
}

struct TermState {
    spec: TermSpec,
    /// `history` samples of `dim` floats; `head` is the slot the next sample goes to.
    ring: Vec<f32>,
    head: usize,
    filled: bool,
    sample: Vec<f32>,
}

/// Builds the observation vector a contract declares. Allocation-free after construction.
pub struct ObservationBuilder {
    terms: Vec<TermState>,
    /// Policy joint i ↔ SDK joint `sdk[i]`.
    sdk: Vec<usize>,
    default_q: Vec<f32>,
    dim: usize,
    /// The leg-phase clock, its per-step advance (rad) and state, when the contract declares one.
    leg: Option<(LegPhase, f64)>,
    phase: [f64; 2],
    standing: bool,
}

/// Advances a [`LegPhase`] clock by one policy step (holosoma `LocomotionPolicy.update_phase_time`).
fn advance_phase(
    lp: &LegPhase,
    dphase: f64,
    cmd: [f32; 3],
    phase: &mut [f64; 2],
    standing: &mut bool,
) {
    use std::f64::consts::PI;
    for p in phase.iter_mut() {
        *p = (*p + dphase + PI) % (2.0 * PI) - PI;
    }
    let lin = f64::from(cmd[0]).hypot(f64::from(cmd[1]));
    if lin < lp.stand_below && f64::from(cmd[2]).abs() < lp.stand_below {
        *phase = [lp.stand; 2];
        *standing = true;
    } else if *standing {
        *phase = lp.start;
        *standing = false;
    }
}

impl ObservationBuilder {
    pub fn new(c: &PolicyContract) -> Self {
        let terms = c
            .terms
            .iter()
            .map(|t| TermState {
                spec: t.clone(),
                ring: vec![0.0; t.dim * t.history],
                head: 0,
                filled: false,
                sample: vec![0.0; t.dim],
            })
            .collect();
        ObservationBuilder {
            terms,
            sdk: c.joint_sdk.clone(),
            default_q: c.default_q.clone(),
            dim: c.obs_dim(),
            leg: c
                .leg_phase
                .map(|lp| (lp, 2.0 * std::f64::consts::PI * c.policy_dt / lp.period)),
            phase: c.leg_phase.map_or([0.0; 2], |lp| lp.start),
            standing: false,
        }
    }

    /// The two leg phases the last build used (rad; zeros without a leg-phase clock).
    pub fn leg_phase(&self) -> [f64; 2] {
        self.phase
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Forgets the history; the next build fills it with its sample.
    pub fn reset(&mut self) {
        for t in &mut self.terms {
            t.ring.fill(0.0);
            t.head = 0;
            t.filled = false;
        }
        if let Some((lp, _)) = &self.leg {
            self.phase = lp.start;
        }
        self.standing = false;
    }

    /// Appends one sample of every term and writes the flattened observation into `out` (length [`Self::dim`]).
    /// `last_action` is the previous raw policy output (policy order).
    pub fn build(&mut self, input: &ObservationInput, last_action: &[f32], out: &mut [f32]) {
        assert_eq!(out.len(), self.dim, "observation buffer length");
        if let Some((lp, dphase)) = &self.leg {
            advance_phase(
                lp,
                *dphase,
                input.velocity_command,
                &mut self.phase,
                &mut self.standing,
            );
        }
        let phase = self.phase;
        let mut off = 0;
        for t in &mut self.terms {
            sample(
                &t.spec.kind,
                input,
                last_action,
                &self.sdk,
                &self.default_q,
                phase,
                &mut t.sample,
            );
            for (k, v) in t.sample.iter_mut().enumerate() {
                *v *= t.spec.scale[k];
                if let Some((lo, hi)) = t.spec.clip {
                    *v = v.clamp(lo, hi);
                }
            }
            let (dim, hist) = (t.spec.dim, t.spec.history);
            if !t.filled {
                for h in 0..hist {
                    t.ring[h * dim..(h + 1) * dim].copy_from_slice(&t.sample);
                }
                t.filled = true;
                t.head = 0;
            } else {
                t.ring[t.head * dim..(t.head + 1) * dim].copy_from_slice(&t.sample);
                t.head = (t.head + 1) % hist;
            }
            // After a write at slot `head - 1`, the oldest sample sits at `head`.
            for h in 0..hist {
                let slot = (t.head + h) % hist;
                out[off + h * dim..off + (h + 1) * dim]
                    .copy_from_slice(&t.ring[slot * dim..(slot + 1) * dim]);
            }
            off += dim * hist;
        }
    }
}

fn sample(
    kind: &TermKind,
    i: &ObservationInput,
    last_action: &[f32],
    sdk: &[usize],
    default_q: &[f32],
    phase: [f64; 2],
    s: &mut [f32],
) {
    let copy3 = |s: &mut [f32], v: [f32; 3]| s.copy_from_slice(&v);
    match *kind {
        TermKind::BaseLinVel => copy3(s, i.base_lin_vel),
        TermKind::BaseAngVel => copy3(s, i.base_ang_vel),
        TermKind::ProjectedGravity => copy3(s, i.projected_gravity),
        TermKind::JointPos => sdk.iter().zip(s.iter_mut()).for_each(|(&j, v)| *v = i.q[j]),
        TermKind::JointPosRel => {
            for (k, (&j, v)) in sdk.iter().zip(s.iter_mut()).enumerate() {
                *v = (i.q[j] as f64 - default_q[k] as f64) as f32;
            }
        }
        TermKind::JointVel => sdk
            .iter()
            .zip(s.iter_mut())
            .for_each(|(&j, v)| *v = i.dq[j]),
        TermKind::ObjectPosB => {
            if i.object_valid {
                copy3(s, to_base_pos(i.root_pos, i.root_quat, i.object_pos))
            } else {
                s.fill(0.0)
            }
        }
        TermKind::ObjectQuatB => {
            if i.object_valid {
                s.copy_from_slice(&to_base_quat(i.root_quat, i.object_quat))
            } else {
                s.fill(0.0)
            }
        }
        TermKind::LastAction => s.copy_from_slice(last_action),
        TermKind::GoalRootPosB => copy3(s, to_base_pos(i.root_pos, i.root_quat, i.goal.root_pos)),
        TermKind::GoalRootQuatB => s.copy_from_slice(&to_base_quat(i.root_quat, i.goal.root_quat)),
        TermKind::GoalJointPos => sdk
            .iter()
            .zip(s.iter_mut())
            .for_each(|(&j, v)| *v = i.goal.q[j]),
        TermKind::GoalObjectPosB => {
            if i.goal.has_object {
                copy3(s, to_base_pos(i.root_pos, i.root_quat, i.goal.object_pos))
            } else {
                s.fill(0.0)
            }
        }
        TermKind::GoalObjectQuatB => {
            if i.goal.has_object {
                s.copy_from_slice(&to_base_quat(i.root_quat, i.goal.object_quat))
            } else {
                s.fill(0.0)
            }
        }
        TermKind::VelocityCommand => copy3(s, i.velocity_command),
        TermKind::CommandLinVel => s.copy_from_slice(&i.velocity_command[..2]),
        TermKind::CommandAngVel => s[0] = i.velocity_command[2],
        TermKind::SinPhase => {
            s[0] = phase[0].sin() as f32;
            s[1] = phase[1].sin() as f32;
        }
        TermKind::CosPhase => {
            s[0] = phase[0].cos() as f32;
            s[1] = phase[1].cos() as f32;
        }
        TermKind::GaitPhase { period } => {
            let phase = (i.time_s % period) / period;
            let a = 2.0 * std::f64::consts::PI * phase;
            s[0] = a.sin() as f32;
            s[1] = a.cos() as f32;
        }
    }
}
