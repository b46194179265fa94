//! The MuJoCo backend of the `sim` process: kino_sim_mujoco's physics plant behind [`Backend`], driven by the
//! `control` process over the bus exactly as the robot would be.
//!
//! Each physics step applies the PD law of the latest joint command, clamped to the effort limits (the plant does
//! that, as the G1's motor drivers do). Like the real robot's bridge, the backend damps on its own authority
//! (kp 0, kd from configuration) when commands stop arriving for `command_stale_ms` of simulated time, when a
//! command fails the joint-limit check, or while the supervisor's override says so. Physics starts with the first
//! command: until a controller is connected the backend publishes the initial state without stepping (a robot
//! standing free with no controller would fall — the gantry of a real bring-up).

use ipc_schemas::{state_flags, JointCommand, ObjectState, RobotState, NUM_JOINTS};
use kino_sim_mujoco::MujocoPlant;

use crate::plant::CommandCheck;
use crate::process::Backend;

/// The backend's own damping.
#[derive(Debug, Clone, Copy)]
pub struct MujocoBackendConfig {
    /// Commands older than this (simulated time) make the backend damp, ms.
    pub command_stale_ms: f64,
    /// Damping gain of the backend's own damping, N·m·s/rad.
    pub damping_kd: f32,
}

impl Default for MujocoBackendConfig {
    fn default() -> Self {
        Self {
            command_stale_ms: 50.0,
            damping_kd: 2.0,
        }
    }
}

pub struct MujocoBackend {
    plant: MujocoPlant,
    stale_steps: u64,
    age_steps: u64,
    has_cmd: bool,
    cmd_valid: bool,
    override_damping: bool,
    damping: bool,
    damp_cmd: JointCommand,
}

impl MujocoBackend {
    pub fn new(plant: MujocoPlant, cfg: MujocoBackendConfig) -> Self {
        let dt = plant.timestep();
        let mut damp_cmd = JointCommand::default();
        damp_cmd.kd = [cfg.damping_kd; NUM_JOINTS];
        Self {
            stale_steps: (cfg.command_stale_ms * 1e-3 / dt).ceil() as u64,
            plant,
            age_steps: 0,
            has_cmd: false,
            cmd_valid: true,
            override_damping: false,
            damping: false,
            damp_cmd,
        }
    }

    pub fn plant(&self) -> &MujocoPlant {
        &self.plant
    }
}

impl Backend for MujocoBackend {
    fn dt(&self) -> f64 {
        self.plant.timestep()
    }

    fn write_state(&mut self, s: &mut RobotState, lockstep: bool) {
        self.plant.write_state(s);
        if lockstep {
            s.flags |= state_flags::LOCKSTEP;
        }
        if self.damping {
            s.flags |= state_flags::BACKEND_DAMPING;
        }
    }

    fn write_object(&mut self, o: &mut ObjectState) -> bool {
        match self.plant.object_state() {
            Some(s) => {
                *o = s;
                true
            }
            None => false,
        }
    }

    fn set_override_damping(&mut self, on: bool) {
        self.override_damping = on;
    }

    fn apply_command(&mut self, cmd: &JointCommand) {
        self.has_cmd = true;
        self.age_steps = 0;
        // A non-finite command is refused by the plant too (the previous one would stay latched); the backend damps.
        self.cmd_valid = CommandCheck::of(cmd) == CommandCheck::Valid;
        if self.cmd_valid {
            self.plant.apply_command(cmd);
        }
    }

    fn step(&mut self) {
        let stale = self.has_cmd && self.age_steps > self.stale_steps;
        let damping = self.override_damping || stale || (self.has_cmd && !self.cmd_valid);
        if damping {
            self.plant.apply_command(&self.damp_cmd);
        }
        self.damping = damping;
        self.plant.step();
        if self.has_cmd {
            self.age_steps += 1;
        }
    }

    fn backend_damping(&self) -> bool {
        self.damping
    }

    fn waits_for_first_command(&self) -> bool {
        true
    }
}
