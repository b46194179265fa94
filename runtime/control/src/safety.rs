//! The safety layer every command passes before it leaves the process.
//!
//! Order: a non-finite value anywhere → the command is replaced by damping; then joint targets are clamped to the
//! joint limits, their change since the previous tick is rate-limited, gains are clamped to the configured bounds
//! and feed-forward torque to the effort limits. Each rewrite is counted.

use ipc_schemas::{ControlMode, JointCommand, NUM_JOINTS};

use crate::config::Resolved;

/// What the safety layer did to one command.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyOutcome {
    /// The command was non-finite and was replaced by damping.
    pub replaced_by_damping: bool,
    /// Number of values clamped (limits, rate, gains, torque).
    pub clamped: u32,
}

/// Writes a damping command (kp 0, kd from configuration) holding the measured pose into `cmd`.
pub fn write_damping(cfg: &Resolved, q_meas: &[f32; NUM_JOINTS], cmd: &mut JointCommand) {
    for i in 0..NUM_JOINTS {
        cmd.q[i] = if q_meas[i].is_finite() {
            q_meas[i]
        } else {
            0.0
        };
        cmd.dq[i] = 0.0;
        cmd.kp[i] = 0.0;
        cmd.kd[i] = cfg.damping_kd[i];
        cmd.tau_ff[i] = 0.0;
    }
    cmd.mode = ControlMode::Damping as u32;
}

/// Applies the safety layer to `cmd` in place. `prev_q` is the previous tick's final target (rate limit reference),
/// `q_meas` the measured pose (used if the command must be replaced by damping).
pub fn apply(
    cfg: &Resolved,
    cmd: &mut JointCommand,
    prev_q: &[f32; NUM_JOINTS],
    q_meas: &[f32; NUM_JOINTS],
) -> SafetyOutcome {
    let mut out = SafetyOutcome::default();
    if cmd.mode == ControlMode::Damping as u32 || cmd.mode == ControlMode::Passive as u32 {
        // Damping and passive commands carry no position gain; only check they are finite.
        if !cmd.is_finite() {
            write_damping(cfg, q_meas, cmd);
            out.replaced_by_damping = true;
        }
        return out;
    }
    if !cmd.is_finite() {
        write_damping(cfg, q_meas, cmd);
        out.replaced_by_damping = true;
        return out;
    }
    for i in 0..NUM_JOINTS {
        let mut q = cmd.q[i];
        let lo = cfg.lower[i];
        let hi = cfg.upper[i];
        if q < lo {
            q = lo;
            out.clamped += 1;
        } else if q > hi {
            q = hi;
            out.clamped += 1;
        }
        let step = q - prev_q[i];
        if step > cfg.max_step {
            q = prev_q[i] + cfg.max_step;
            out.clamped += 1;
        } else if step < -cfg.max_step {
            q = prev_q[i] - cfg.max_step;
            out.clamped += 1;
        }
        cmd.q[i] = q;
        let clamp = |v: &mut f32, lo: f32, hi: f32, n: &mut u32| {
            if *v < lo {
                *v = lo;
                *n += 1;
            } else if *v > hi {
                *v = hi;
                *n += 1;
            }
        };
        clamp(&mut cmd.kp[i], 0.0, cfg.max_kp, &mut out.clamped);
        clamp(&mut cmd.kd[i], 0.0, cfg.max_kd, &mut out.clamped);
        clamp(
            &mut cmd.tau_ff[i],
            -cfg.effort[i],
            cfg.effort[i],
            &mut out.clamped,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ControlConfig;

    fn cfg() -> Resolved {
        ControlConfig::default().resolve().unwrap()
    }

    fn hold_cmd(c: &Resolved) -> JointCommand {
        JointCommand {
            q: c.default_q,
            kp: c.hold_kp,
            kd: c.hold_kd,
            mode: ControlMode::HoldPose as u32,
            ..Default::default()
        }
    }

    #[test]
    fn a_nan_target_turns_the_whole_command_into_damping() {
        let c = cfg();
        let mut cmd = hold_cmd(&c);
        cmd.q[7] = f32::NAN;
        let q_meas = c.default_q;
        let o = apply(&c, &mut cmd, &c.default_q, &q_meas);
        assert!(o.replaced_by_damping);
        assert_eq!(cmd.mode, ControlMode::Damping as u32);
        assert!(cmd.kp.iter().all(|&k| k == 0.0));
        assert!(cmd.is_finite());
    }

    #[test]
    fn targets_outside_the_joint_limits_are_clamped_to_them() {
        let mut c = cfg();
        c.max_step = 100.0;
        let mut cmd = hold_cmd(&c);
        cmd.q[3] = 10.0; // left knee upper limit 2.8798
        cmd.q[5] = -10.0;
        let o = apply(&c, &mut cmd, &c.default_q, &c.default_q);
        assert_eq!(cmd.q[3], c.upper[3]);
        assert_eq!(cmd.q[5], c.lower[5]);
        assert_eq!(o.clamped, 2);
    }

    #[test]
    fn a_target_jump_is_limited_to_the_per_tick_rate() {
        let c = cfg();
        let mut cmd = hold_cmd(&c);
        cmd.q[0] = c.default_q[0] + 1.0;
        apply(&c, &mut cmd, &c.default_q, &c.default_q);
        assert!((cmd.q[0] - (c.default_q[0] + c.max_step)).abs() < 1e-6);
    }

    #[test]
    fn excessive_gains_and_torques_are_clamped() {
        let c = cfg();
        let mut cmd = hold_cmd(&c);
        cmd.kp[0] = 1e6;
        cmd.kd[0] = -1.0;
        cmd.tau_ff[0] = 1e4;
        apply(&c, &mut cmd, &c.default_q, &c.default_q);
        assert_eq!(cmd.kp[0], c.max_kp);
        assert_eq!(cmd.kd[0], 0.0);
        assert_eq!(cmd.tau_ff[0], c.effort[0]);
    }
}
