//! The `sim` process loop of a robot backend (the kinematic plant, MuJoCo): publish state, apply the latest
//! command, step.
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
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct BackendReport {
    pub steps: u64,
    pub commands_applied: u64,
    pub invalid_commands: u64,
    pub backend_damping_steps: u64,
    pub lockstep_waits_timed_out: u64,
    /// The object's last state from the backend itself (MuJoCo: its physics, whichever topic it went to) —
    /// position and quaternion (w, x, y, z): where the task left it, for evaluation.
    #[serde(default)]
    pub object_final: Option<[f32; 7]>,
    /// The object's highest centre above its first reported height, m (the backend's own state).
    #[serde(default)]
    pub object_lift_max_m: Option<f32>,
}

/// The bus ports of a backend.
pub struct BackendIo {
    pub state: Publisher<RobotState>,
    pub object: Publisher<ObjectState>,
    pub command: Subscriber<JointCommand>,
    pub goal: Subscriber<Goal>,
    pub safety: Subscriber<SafetyOverride>,
    /// The simulator's truth while the state carries robot-like sensing (evaluation only).
    pub truth: Publisher<RobotState>,
}

impl BackendIo {
    pub fn open(bus: &Bus) -> Result<Self, BusError> {
        Self::open_with(bus, ipc_schemas::Topic::ObjectState)
    }

    /// With the object's state on `object_topic`: the object-state topic, or, where the perception process
    /// publishes what the runtime uses, the object-truth topic (evaluation only).
    pub fn open_with(bus: &Bus, object_topic: ipc_schemas::Topic) -> Result<Self, BusError> {
        Ok(Self {
            state: bus.publisher()?,
            // The object-state topic is a latest-value one (a blackboard); the truth is a stream.
            object: if object_topic == ipc_schemas::Topic::ObjectState {
                bus.publisher()?
            } else {
                bus.pubsub_service_for::<ObjectState>(object_topic)?
                    .publisher(bus.source())?
            },
            command: bus.subscriber()?,
            goal: bus.subscriber()?,
            safety: bus.subscriber()?,
            truth: bus
                .pubsub_service_for::<RobotState>(ipc_schemas::Topic::GroundTruth)?
                .publisher(bus.source())?,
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
    /// Lockstep, never ahead of the wall clock: a step waits until the wall clock has caught up with simulated
    /// time (behind it, nothing waits). For processes that run on the wall clock beside the loop — a camera and
    /// the perception that reads it see the robot move at its real speed, not several times faster.
    pub paced: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            lockstep: false,
            max_steps: None,
            object_every: 10,
            lockstep_timeout: Duration::from_millis(100),
            paced: false,
        }
    }
}

/// A robot backend the sim process can run: it reports its state, latches the latest joint command and steps.
pub trait Backend {
    /// Step period, s.
    fn dt(&self) -> f64;
    fn write_state(&mut self, s: &mut RobotState, lockstep: bool);
    /// The truth of the state last written, when the state itself is not the truth (robot-like sensing).
    fn ground_truth(&self) -> Option<&RobotState> {
        None
    }
    /// Writes the object's state; false when the backend has no object.
    fn write_object(&mut self, o: &mut ObjectState) -> bool;
    /// The executive's goal (the kinematic plant walks its base to it; physics ignores it).
    fn set_goal(&mut self, _goal: &Goal) {}
    /// Supervisor override: damping on the backend's own authority until cleared.
    fn set_override_damping(&mut self, on: bool);
    fn apply_command(&mut self, cmd: &JointCommand);
    fn step(&mut self);
    /// Whether the backend damps on its own authority this step (stale/invalid commands, the override).
    fn backend_damping(&self) -> bool;
    /// Physics that must not run before a controller is connected (a free-standing robot would fall): the
    /// backend publishes its state but does not step until the first command arrives.
    fn waits_for_first_command(&self) -> bool {
        false
    }
}

impl Backend for KinematicPlant {
    fn dt(&self) -> f64 {
        self.config().dt
    }
    fn write_state(&mut self, s: &mut RobotState, lockstep: bool) {
        KinematicPlant::write_state(self, s, lockstep)
    }
    fn write_object(&mut self, o: &mut ObjectState) -> bool {
        KinematicPlant::write_object(self, o);
        true
    }
    fn set_goal(&mut self, goal: &Goal) {
        KinematicPlant::set_goal(self, goal)
    }
    fn set_override_damping(&mut self, on: bool) {
        KinematicPlant::set_override_damping(self, on)
    }
    fn apply_command(&mut self, cmd: &JointCommand) {
        KinematicPlant::apply_command(self, cmd)
    }
    fn step(&mut self) {
        KinematicPlant::step(self)
    }
    fn backend_damping(&self) -> bool {
        KinematicPlant::backend_damping(self)
    }
}

fn take_inputs<B: Backend>(
    plant: &mut B,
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
    run_backend(plant, io, opts, stop)
}

/// Runs a backend on the bus until `stop` is set (or `max_steps`).
pub fn run_backend<B: Backend>(
    plant: &mut B,
    io: &mut BackendIo,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> BackendReport {
    let mut report = BackendReport::default();
    let mut state = RobotState::default();
    let mut object = ObjectState::default();
    let mut timer = PeriodicTimer::new((plant.dt() * 1e9) as u64);
    let mut last_cmd_seq = 0u64;
    let mut paced_t0: Option<std::time::Instant> = None;
    let mut object_z0: Option<f32> = None;
    loop {
        if stop.load(Ordering::Relaxed)
            || opts.max_steps.map(|m| report.steps >= m).unwrap_or(false)
        {
            break;
        }
        plant.write_state(&mut state, opts.lockstep);
        let _ = io.state.publish(&state);
        if let Some(t) = plant.ground_truth() {
            let _ = io.truth.publish(t);
        }
        let state_seq = io.state.last_seq();
        if report.steps % opts.object_every == 0 && plant.write_object(&mut object) {
            let _ = io.object.publish(&object);
            if object.valid != 0 {
                let (p, q) = (object.pos, object.quat);
                report.object_final = Some([p[0], p[1], p[2], q[0], q[1], q[2], q[3]]);
                let z0 = *object_z0.get_or_insert(p[2]);
                let lift = report.object_lift_max_m.unwrap_or(0.0).max(p[2] - z0);
                report.object_lift_max_m = Some(lift);
            }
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
        if report.commands_applied == 0 && plant.waits_for_first_command() {
            if !opts.lockstep {
                // Keep publishing at the rate; physics time starts with the first command.
                continue;
            }
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        if opts.lockstep && opts.paced {
            let t0 = *paced_t0.get_or_insert_with(std::time::Instant::now);
            let sim = Duration::from_secs_f64(report.steps as f64 * plant.dt());
            if let Some(ahead) = sim.checked_sub(t0.elapsed()) {
                std::thread::sleep(ahead);
            }
        }
        plant.step();
        if plant.backend_damping() {
            report.backend_damping_steps += 1;
        }
        report.steps += 1;
    }
    report
}
