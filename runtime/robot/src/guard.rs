//! A backend's self-protection, written once for every backend (the kinematic plant, the MuJoCo backend, the G1
//! bridge): it damps on its own authority when no command has come yet (where the backend asks for that), when
//! the latest command is older than the limit, when the latest command is unusable, or while the supervisor's
//! override says so. The backend keeps its own clock (simulated or CLOCK_MONOTONIC, in ns) and its own check of a
//! command; the guard only decides. Allocation-free.

use ipc_schemas::JointCommand;

use crate::joints::JOINTS;

/// Classification of one incoming command against the joint table (a valid control never sends an invalid one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandCheck {
    Valid,
    NonFinite,
    TargetOutsideLimits,
    GainOutOfRange,
    TorqueOutOfRange,
}

impl CommandCheck {
    pub fn of(cmd: &JointCommand) -> Self {
        if !cmd.is_finite() {
            return Self::NonFinite;
        }
        for (i, j) in JOINTS.iter().enumerate() {
            if cmd.kp[i] < 0.0 || cmd.kd[i] < 0.0 || cmd.kp[i] > 2000.0 || cmd.kd[i] > 200.0 {
                return Self::GainOutOfRange;
            }
            if cmd.kp[i] > 0.0
                && (cmd.q[i] < j.lower as f32 - 1e-3 || cmd.q[i] > j.upper as f32 + 1e-3)
            {
                return Self::TargetOutsideLimits;
            }
            if cmd.tau_ff[i].abs() > j.effort as f32 + 1e-3 {
                return Self::TorqueOutOfRange;
            }
        }
        Self::Valid
    }
}

/// Why the backend damps instead of applying the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DampCause {
    /// The supervisor's override (control died).
    Override,
    /// No command yet (only for a backend built with `damp_before_first_command`).
    NoCommand,
    /// The latest command is older than the limit.
    Stale { age_ns: u64 },
    /// The latest command failed the backend's check.
    Invalid,
}

/// The decision state of one backend.
#[derive(Debug, Clone)]
pub struct CommandGuard {
    stale_after_ns: u64,
    damp_before_first_command: bool,
    last_command_ns: Option<u64>,
    last_valid: bool,
    override_damping: bool,
}

impl CommandGuard {
    /// Damps when the latest command is more than `stale_after_ns` old; before the first command it damps only
    /// when `damp_before_first_command` (a backend whose physics waits for the first command need not).
    pub fn new(stale_after_ns: u64, damp_before_first_command: bool) -> Self {
        Self {
            stale_after_ns,
            damp_before_first_command,
            last_command_ns: None,
            last_valid: true,
            override_damping: false,
        }
    }

    /// `stale_ms` as the limit in ns.
    pub fn stale_ms(stale_ms: f64, damp_before_first_command: bool) -> Self {
        Self::new((stale_ms * 1e6).round() as u64, damp_before_first_command)
    }

    /// A command arrived (or was written) at `at_ns`; `valid` is the backend's own check of it.
    pub fn on_command(&mut self, at_ns: u64, valid: bool) {
        self.last_command_ns = Some(at_ns);
        self.last_valid = valid;
    }

    /// The supervisor's override: damping on the backend's own authority until cleared.
    pub fn set_override(&mut self, on: bool) {
        self.override_damping = on;
    }

    pub fn has_command(&self) -> bool {
        self.last_command_ns.is_some()
    }

    /// Why the backend must damp at `now_ns`, or `None` when the latest command may be applied.
    pub fn damp_cause(&self, now_ns: u64) -> Option<DampCause> {
        if self.override_damping {
            return Some(DampCause::Override);
        }
        let Some(at) = self.last_command_ns else {
            return self
                .damp_before_first_command
                .then_some(DampCause::NoCommand);
        };
        let age_ns = now_ns.saturating_sub(at);
        if age_ns > self.stale_after_ns {
            return Some(DampCause::Stale { age_ns });
        }
        (!self.last_valid).then_some(DampCause::Invalid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_guard_damps_on_override_missing_stale_or_invalid_commands_and_otherwise_lets_them_through(
    ) {
        let mut g = CommandGuard::stale_ms(50.0, true);
        assert_eq!(g.damp_cause(0), Some(DampCause::NoCommand));
        g.on_command(1_000_000, true);
        assert_eq!(
            g.damp_cause(51_000_000),
            None,
            "exactly at the limit is fresh"
        );
        assert_eq!(
            g.damp_cause(51_000_001),
            Some(DampCause::Stale { age_ns: 50_000_001 })
        );
        g.on_command(60_000_000, false);
        assert_eq!(g.damp_cause(60_000_000), Some(DampCause::Invalid));
        g.on_command(61_000_000, true);
        g.set_override(true);
        assert_eq!(g.damp_cause(61_000_000), Some(DampCause::Override));
        g.set_override(false);
        assert_eq!(g.damp_cause(61_000_000), None);
        // A backend whose physics waits for the first command does not damp before it.
        assert_eq!(
            CommandGuard::stale_ms(50.0, false).damp_cause(10_000_000_000),
            None
        );
    }

    #[test]
    fn invalid_commands_are_classified_by_their_first_fault() {
        let mut c = JointCommand::default();
        assert_eq!(CommandCheck::of(&c), CommandCheck::Valid);
        c.kp[0] = 10.0;
        c.q[0] = 100.0;
        assert_eq!(CommandCheck::of(&c), CommandCheck::TargetOutsideLimits);
        c.kd[0] = -1.0; // gains are checked before the target, joint by joint
        assert_eq!(CommandCheck::of(&c), CommandCheck::GainOutOfRange);
        c.dq[5] = f32::NAN;
        assert_eq!(CommandCheck::of(&c), CommandCheck::NonFinite);
        let mut t = JointCommand::default();
        t.tau_ff[0] = 1e6;
        assert_eq!(CommandCheck::of(&t), CommandCheck::TorqueOutOfRange);
    }
}
