//! The `sim` process loop for the kinematic plant: publish state, apply the latest command, step.
//!
//! Real-time mode steps on a 500 Hz absolute-deadline timer and applies whatever command is latest (the control
//! loop drives it as it would the robot). Lockstep mode publishes a state, waits for the command computed from it,
//! then steps: deterministic, as fast as the CPU allows.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ipc_schemas::{ControlMode, Goal, JointCommand, ObjectState, RobotState, SafetyOverride};
use kino_bus::{Bus, BusError, Publisher, Subscriber};
use kino_rt::{now_ns, PeriodicTimer};

use crate::plant::{CommandCheck, KinematicPlant};

/// What a backend run saw (printed as JSON on exit).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BackendReport {
    pub steps: u64,
    pub commands_applied: u64,
    pub invalid_commands: u64,
    pub backend_damping_steps: u64,
    pub lockstep_waits_timed_out: u64,
}

/// The bus ports of a backend.
pub struct BackendIo {
    pub state: Publisher<RobotState>,
    pub object: Publisher<ObjectState>,
    pub command: Subscriber<JointCommand>,
    pub goal: Subscriber<Goal>,
    pub safety: Subscriber<SafetyOverride>,
}

impl BackendIo {
    pub fn open(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self {
            state: bus.publisher()?,
            object: bus.publisher()?,
            command: bus.subscriber()?,
            goal: bus.subscriber()?,
            safety: bus.subscriber()?,
        })
    }
}

/// Options of a backend run.
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    pub lockstep: bool,
    pub max_steps: Option<u64>,
    /// Publish the object state every N steps.
    pub object_every: u64,
    /// Lockstep: how long to wait for the command of the current state before stepping on anyway (the plant then
    /// damps on its own once commands are stale).
    pub lockstep_timeout: Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            lockstep: false,
            max_steps: None,
            object_every: 10,
            lockstep_timeout: Duration::from_millis(100),
        }
    }
}

fn take_inputs(
    plant: &mut KinematicPlant,
    io: &mut BackendIo,
    report: &mut BackendReport,
    last_cmd_seq: &mut u64,
) {
    if io.goal.poll() {
        if let Some(g) = io.goal.latest() {
            plant.set_goal(g);
        }
    }
    if io.safety.poll() {
        if let Some(o) = io.safety.latest() {
            plant.set_override_damping(o.mode == ControlMode::Damping as u32);
        }
    }
    io.command.poll();
    if let Some(c) = io.command.latest() {
        if c.header.seq != *last_cmd_seq {
            *last_cmd_seq = c.header.seq;
            if CommandCheck::of(c) != CommandCheck::Valid {
                report.invalid_commands += 1;
            }
            plant.apply_command(c);
            report.commands_applied += 1;
        }
    }
}

/// Runs the kinematic plant on the bus until `stop` is set.
pub fn run_kinematic(
    plant: &mut KinematicPlant,
    io: &mut BackendIo,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> BackendReport {
    let mut report = BackendReport::default();
    let mut state = RobotState::default();
    let mut object = ObjectState::default();
    let mut timer = PeriodicTimer::new((plant.config().dt * 1e9) as u64);
    let mut last_cmd_seq = 0u64;
    loop {
        if stop.load(Ordering::Relaxed)
            || opts.max_steps.map(|m| report.steps >= m).unwrap_or(false)
        {
            break;
        }
        plant.write_state(&mut state, opts.lockstep);
        let _ = io.state.publish(&state);
        let state_seq = io.state.last_seq();
        if report.steps % opts.object_every == 0 {
            plant.write_object(&mut object);
            let _ = io.object.publish(&object);
        }
        if opts.lockstep {
            // Wait for the command computed from this very state.
            let t0 = now_ns();
            let timeout = opts.lockstep_timeout.as_nanos() as u64;
            let mut spins = 0u32;
            loop {
                io.command.poll();
                if io
                    .command
                    .latest()
                    .map(|c| c.state_seq >= state_seq)
                    .unwrap_or(false)
                {
                    break;
                }
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                if now_ns() - t0 > timeout {
                    report.lockstep_waits_timed_out += 1;
                    break;
                }
                spins += 1;
                if spins < 64 {
                    std::hint::spin_loop();
                } else {
                    std::thread::sleep(Duration::from_micros(20));
                }
            }
        } else {
            timer.wait();
        }
        take_inputs(plant, io, &mut report, &mut last_cmd_seq);
        plant.step();
        if plant.backend_damping() {
            report.backend_damping_steps += 1;
        }
        report.steps += 1;
    }
    report
}
