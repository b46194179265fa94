//! The bridge's hardware safety layer: a pure, tick-driven state machine.
//!
//! Inputs: accepted LowState frames (already CRC-checked), the latest joint command from the bus, and the clock.
//! Output per tick: the `LowCmd_` to send (or nothing before the robot has been seen). All times are
//! CLOCK_MONOTONIC nanoseconds supplied by the caller, so tests drive it without sleeping.
//!
//! Rules (issue #10):
//! - nothing is sent until a LowState has arrived; its `mode_machine` must be the configured robot, otherwise the
//!   bridge refuses for good;
//! - LowState older than the limit → damping (the robot may still hear us even if we do not hear it);
//! - no command yet, a command older than the limit (control dead or silent), or one that fails the limits →
//!   damping; a bad command is never forwarded, not even partly;
//! - the e-stop button combination latches damping until its buttons are released and the release combination
//!   is pressed.

use crate::codec::{LowCmd, LowState, MotorCmd};
use crate::config::SafetyConfig;
use kino_robot::guard::{CommandGuard, DampCause as GuardCause};
use kino_robot::{JOINTS, NUM_JOINTS};

/// What control asks for, in SDK joint order: the bridge-side view of the bus joint command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTargets {
    /// Sequence number of the bus message (traced into LowCmd when configured).
    pub seq: u64,
    /// CLOCK_MONOTONIC ns at which control published it; its age decides staleness.
    pub stamp_ns: u64,
    /// Control itself asks for damping (its own safety fallback): the bridge sends its damping command.
    pub damping: bool,
    pub q: [f32; NUM_JOINTS],
    pub dq: [f32; NUM_JOINTS],
    pub kp: [f32; NUM_JOINTS],
    pub kd: [f32; NUM_JOINTS],
    pub tau: [f32; NUM_JOINTS],
}

impl JointTargets {
    pub fn zeroed() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            damping: false,
            q: [0.0; NUM_JOINTS],
            dq: [0.0; NUM_JOINTS],
            kp: [0.0; NUM_JOINTS],
            kd: [0.0; NUM_JOINTS],
            tau: [0.0; NUM_JOINTS],
        }
    }
}

/// Which field of a command broke a limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    Q,
    Dq,
    Kp,
    Kd,
    Tau,
}

/// Why the bridge sends damping instead of control's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DampingCause {
    /// No joint command has arrived since start.
    NoCommand,
    /// The latest joint command is older than the limit: control is dead or silent.
    CommandStale { age_ms: f64 },
    /// The latest command failed the limits at this joint and field (it is never forwarded).
    CommandRejected {
        joint: usize,
        field: Field,
        value: f32,
    },
    /// Control itself asked for damping.
    Requested,
    /// No LowState for longer than the limit.
    LowStateStale { age_ms: f64 },
    /// The e-stop combination was pressed; latched until released on purpose.
    EStop,
}

/// What one tick decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Nothing to send: waiting for the first LowState.
    WaitingForState,
    /// The robot is not the configured one; the bridge must stop without ever commanding it.
    Refused {
        mode_machine: u8,
        expected: u8,
    },
    /// Forward control's command (sequence number).
    Forward {
        seq: u64,
    },
    Damping(DampingCause),
}

impl Decision {
    /// A coarse class used to log transitions once rather than every tick.
    pub fn class(&self) -> u8 {
        match self {
            Decision::WaitingForState => 0,
            Decision::Refused { .. } => 1,
            Decision::Forward { .. } => 2,
            Decision::Damping(DampingCause::NoCommand) => 3,
            Decision::Damping(DampingCause::CommandStale { .. }) => 4,
            Decision::Damping(DampingCause::CommandRejected { .. }) => 5,
            Decision::Damping(DampingCause::Requested) => 6,
            Decision::Damping(DampingCause::LowStateStale { .. }) => 7,
            Decision::Damping(DampingCause::EStop) => 8,
        }
    }
}

/// Counters for telemetry and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounters {
    pub states: u64,
    pub commands_forwarded: u64,
    pub commands_rejected: u64,
    pub damping_ticks: u64,
    pub estops: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    WaitingForState,
    Refused { mode_machine: u8 },
    Running,
}

/// Per-joint limits the command must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Limit {
    lower: f32,
    upper: f32,
    velocity: f32,
    effort: f32,
}

pub struct Safety {
    cfg: SafetyConfig,
    limits: [Limit; NUM_JOINTS],
    lowstate_timeout_ns: u64,
    /// The backend guard every backend shares: no command yet, a stale one, an unusable one → damping.
    guard: CommandGuard,
    phase: Phase,
    mode_machine: u8,
    last_state_ns: u64,
    last_tick: u32,
    command: Option<JointTargets>,
    estop_latched: bool,
    /// The e-stop buttons have been let go since the latch, so the release combination may now clear it.
    estop_buttons_released: bool,
    counters: SafetyCounters,
}

fn ms_to_ns(ms: f64) -> u64 {
    (ms * 1e6).round() as u64
}

impl Safety {
    pub fn new(cfg: SafetyConfig) -> Self {
        let limits = std::array::from_fn(|i| {
            let j = &JOINTS[i];
            Limit {
                lower: j.lower as f32,
                upper: j.upper as f32,
                velocity: j.velocity as f32,
                effort: j.effort as f32,
            }
        });
        Self {
            lowstate_timeout_ns: ms_to_ns(cfg.lowstate_timeout_ms),
            guard: CommandGuard::new(ms_to_ns(cfg.command_timeout_ms), true),
            cfg,
            limits,
            phase: Phase::WaitingForState,
            mode_machine: 0,
            last_state_ns: 0,
            last_tick: 0,
            command: None,
            estop_latched: false,
            estop_buttons_released: false,
            counters: SafetyCounters::default(),
        }
    }

    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }
    pub fn counters(&self) -> SafetyCounters {
        self.counters
    }
    pub fn estop_latched(&self) -> bool {
        self.estop_latched
    }
    /// `mode_machine` of the latest accepted LowState (copied into every command).
    pub fn mode_machine(&self) -> u8 {
        self.mode_machine
    }

    /// A CRC-valid LowState arrived at `now_ns`.
    pub fn on_lowstate(&mut self, now_ns: u64, state: &LowState) {
        self.counters.states += 1;
        match self.phase {
            Phase::Refused { .. } => return,
            Phase::WaitingForState if state.mode_machine != self.cfg.expected_mode_machine => {
                self.phase = Phase::Refused {
                    mode_machine: state.mode_machine,
                };
                return;
            }
            Phase::WaitingForState => self.phase = Phase::Running,
            Phase::Running => {}
        }
        if state.mode_machine != self.cfg.expected_mode_machine {
            // The robot changed its identity mid-run: nothing it says can be trusted any more. Latch the e-stop
            // so only a deliberate release (after a human has looked) resumes control.
            self.latch_estop();
            return;
        }
        self.mode_machine = state.mode_machine;
        self.last_state_ns = now_ns;
        self.last_tick = state.tick;

        let buttons = crate::remote::buttons(&state.wireless_remote);
        if self.cfg.estop_buttons.held(buttons) {
            self.latch_estop();
        } else if self.estop_latched {
            if self.cfg.estop_buttons.released(buttons) {
                self.estop_buttons_released = true;
            }
            if self.estop_buttons_released && self.cfg.estop_release_buttons.held(buttons) {
                self.estop_latched = false;
            }
        }
    }

    fn latch_estop(&mut self) {
        if !self.estop_latched {
            self.counters.estops += 1;
        }
        self.estop_latched = true;
        self.estop_buttons_released = false;
    }

    /// The latest joint command read from the bus (the same one may be offered again every tick).
    pub fn on_command(&mut self, cmd: &JointTargets) {
        self.command = Some(*cmd);
        // Age from control's own stamp; control's damping request and the limits are checked in `decision`.
        self.guard.on_command(cmd.stamp_ns, true);
    }

    /// Checks a command against the limits; the first violation found.
    pub fn check(&self, cmd: &JointTargets) -> Result<(), (usize, Field, f32)> {
        for i in 0..NUM_JOINTS {
            let l = &self.limits[i];
            let (q, dq, kp, kd, tau) = (cmd.q[i], cmd.dq[i], cmd.kp[i], cmd.kd[i], cmd.tau[i]);
            if !(kp.is_finite() && (0.0..=self.cfg.kp_max).contains(&kp)) {
                return Err((i, Field::Kp, kp));
            }
            if !(kd.is_finite() && (0.0..=self.cfg.kd_max).contains(&kd)) {
                return Err((i, Field::Kd, kd));
            }
            // A position target outside the joint's range would drive it into its end stop.
            if !(q.is_finite() && (l.lower..=l.upper).contains(&q)) {
                return Err((i, Field::Q, q));
            }
            if !(dq.is_finite() && dq.abs() <= l.velocity) {
                return Err((i, Field::Dq, dq));
            }
            if !(tau.is_finite() && tau.abs() <= l.effort) {
                return Err((i, Field::Tau, tau));
            }
        }
        Ok(())
    }

    /// Decides what to send at `now_ns` and writes it into `out` (sealed with its CRC) unless nothing is to be sent.
    pub fn tick(&mut self, now_ns: u64, out: &mut LowCmd) -> Decision {
        let decision = self.decision(now_ns);
        match decision {
            Decision::WaitingForState | Decision::Refused { .. } => return decision,
            Decision::Forward { .. } => {
                let cmd = self.command.as_ref().expect("forward implies a command");
                self.counters.commands_forwarded += 1;
                fill_forward(out, cmd);
            }
            Decision::Damping(cause) => {
                self.counters.damping_ticks += 1;
                if matches!(cause, DampingCause::CommandRejected { .. }) {
                    self.counters.commands_rejected += 1;
                }
                fill_damping(out, self.cfg.damping_kd);
            }
        }
        out.mode_pr = 0;
        out.mode_machine = self.mode_machine;
        out.reserve = [0; 4];
        if self.cfg.trace_in_reserve {
            out.reserve[0] = self.last_tick;
            out.reserve[1] = match decision {
                Decision::Forward { seq } => seq as u32,
                _ => 0,
            };
        }
        out.seal();
        decision
    }

    /// What [`Safety::tick`] would decide at `now_ns`, without counting or writing anything.
    pub fn decision(&self, now_ns: u64) -> Decision {
        match self.phase {
            Phase::WaitingForState => return Decision::WaitingForState,
            Phase::Refused { mode_machine } => {
                return Decision::Refused {
                    mode_machine,
                    expected: self.cfg.expected_mode_machine,
                }
            }
            Phase::Running => {}
        }
        if self.estop_latched {
            return Decision::Damping(DampingCause::EStop);
        }
        let state_age = now_ns.saturating_sub(self.last_state_ns);
        if state_age > self.lowstate_timeout_ns {
            return Decision::Damping(DampingCause::LowStateStale {
                age_ms: state_age as f64 / 1e6,
            });
        }
        match self.guard.damp_cause(now_ns) {
            Some(GuardCause::NoCommand) => return Decision::Damping(DampingCause::NoCommand),
            Some(GuardCause::Stale { age_ns }) => {
                return Decision::Damping(DampingCause::CommandStale {
                    age_ms: age_ns as f64 / 1e6,
                })
            }
            // Neither is given to this guard: commands are checked below, with the offending field.
            Some(GuardCause::Override | GuardCause::Invalid) | None => {}
        }
        let Some(cmd) = self.command.as_ref() else {
            return Decision::Damping(DampingCause::NoCommand);
        };
        if cmd.damping {
            return Decision::Damping(DampingCause::Requested);
        }
        if let Err((joint, field, value)) = self.check(cmd) {
            return Decision::Damping(DampingCause::CommandRejected {
                joint,
                field,
                value,
            });
        }
        Decision::Forward { seq: cmd.seq }
    }
}

/// Motors 0..29 enabled with control's targets; 29..35 (absent on the 29-DoF G1) disabled and zero.
fn fill_forward(out: &mut LowCmd, cmd: &JointTargets) {
    for (i, m) in out.motor_cmd.iter_mut().enumerate() {
        *m = if i < NUM_JOINTS {
            MotorCmd {
                mode: 1,
                q: cmd.q[i],
                dq: cmd.dq[i],
                tau: cmd.tau[i],
                kp: cmd.kp[i],
                kd: cmd.kd[i],
                reserve: 0,
            }
        } else {
            MotorCmd::default()
        };
    }
}

/// The damping command of unitree_rl_gym's deploy_real: enabled, q = dq = tau = 0, kp = 0, kd = `kd`.
fn fill_damping(out: &mut LowCmd, kd: f32) {
    for (i, m) in out.motor_cmd.iter_mut().enumerate() {
        *m = if i < NUM_JOINTS {
            MotorCmd {
                mode: 1,
                q: 0.0,
                dq: 0.0,
                tau: 0.0,
                kp: 0.0,
                kd,
                reserve: 0,
            }
        } else {
            MotorCmd::default()
        };
    }
}

/// The complete damping command for `mode_machine` (PR mode, no trace), sealed: what the bridge sends on its way out.
pub fn fill_damping_command(out: &mut LowCmd, kd: f32, mode_machine: u8) {
    fill_damping(out, kd);
    out.mode_pr = 0;
    out.mode_machine = mode_machine;
    out.reserve = [0; 4];
    out.seal();
}

/// Whether a command is the bridge's damping command for `kd` (what the peers in the tests look for).
pub fn is_damping(cmd: &LowCmd, kd: f32) -> bool {
    cmd.motor_cmd.iter().enumerate().all(|(i, m)| {
        if i < NUM_JOINTS {
            m.mode == 1 && m.kp == 0.0 && m.kd == kd && m.q == 0.0 && m.dq == 0.0 && m.tau == 0.0
        } else {
            *m == MotorCmd::default()
        }
    })
}
