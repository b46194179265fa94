//! A velocity-commanded walking policy in the loop with the MuJoCo plant, lockstep: every physics step the
//! latest joint command's PD is applied; every `decimation` steps (10 at dt 0.002 → 50 Hz, per the policy
//! contract) the observation is built from the robot state and the policy runs. Same order as the reference
//! loop of the released policy (shared/policies/g1_locomotion/README.md): PD → mj_step → counter++, and on every
//! 10th count obs → policy → targets; the first 10 steps command the default pose.
//!
//! It lives here, above both the physics (`kino_sim_mujoco`) and the policy runtime (`kino_policy`) in the
//! runtime order, so that the physics crate does not depend on the policy's.
use ipc_schemas::geom::{quat_tilt, quat_yaw};
use ipc_schemas::{ControlMode, JointCommand, RobotState, NUM_JOINTS};
use kino_policy::{ActionOutput, ObservationInput, Policy, PolicyController};
use kino_sim_mujoco::{Mode, MujocoPlant, Pacer, SimError};
use serde::Serialize;
use std::time::{Duration, Instant};

/// Why a walk could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum WalkError {
    /// The policy does not fit the plant (its period, its joints), or could not be loaded.
    #[error("policy: {0}")]
    Policy(String),
    /// The MuJoCo plant failed (loading the scene).
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// The plant, the policy controller and the command between them.
pub struct Walker {
    plant: MujocoPlant,
    ctl: PolicyController,
    driven: [bool; NUM_JOINTS],
    cmd: JointCommand,
    out: ActionOutput,
    state: RobotState,
    /// (vx, vy, wz) fed to the policy's velocity-command term.
    pub velocity_command: [f64; 3],
    ticks: u64,
}

impl Walker {
    /// Put `policy` in the loop with `plant` (starting from the plant's current state, normally just reset).
    /// Joints the policy does not drive are held with the plant's robot configuration (its hold gains and
    /// targets), not the contract's: the scene decides how the simulated upper body is held.
    pub fn new(plant: MujocoPlant, policy: Policy) -> Result<Self, WalkError> {
        let c = policy.contract();
        let expect = c.decimation as f64 * plant.timestep();
        if (expect - c.policy_dt).abs() > 1e-9 {
            return Err(WalkError::Policy(format!(
                "policy period {} s is not decimation {} × physics dt {} s",
                c.policy_dt,
                c.decimation,
                plant.timestep()
            )));
        }
        let mut driven = [false; NUM_JOINTS];
        for &i in &c.joint_sdk {
            driven[i] = true;
        }
        if let Some(missing) = c.joint_sdk.iter().find(|&&i| !plant.has_joint(i)) {
            return Err(WalkError::Policy(format!(
                "the policy drives SDK joint {missing}, which the model lacks"
            )));
        }
        // Before the first policy step: the default pose with the policy's gains, the rest held.
        let mut cmd = plant.hold_command();
        for (k, &i) in c.joint_sdk.iter().enumerate() {
            cmd.q[i] = c.default_q[k];
            cmd.kp[i] = c.kp[k];
            cmd.kd[i] = c.kd[k];
        }
        cmd.mode = ControlMode::Policy as u32;
        let mut ctl = PolicyController::new(policy);
        ctl.reset();
        Ok(Walker {
            plant,
            ctl,
            driven,
            cmd,
            out: ActionOutput::default(),
            state: RobotState::default(),
            velocity_command: [0.0; 3],
            ticks: 0,
        })
    }

    pub fn plant(&self) -> &MujocoPlant {
        &self.plant
    }

    pub fn plant_mut(&mut self) -> &mut MujocoPlant {
        &mut self.plant
    }

    /// The state published after the last step.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// The observation of the last policy step.
    pub fn last_observation(&self) -> &[f32] {
        self.ctl.last_observation()
    }

    /// The raw action of the last policy step.
    pub fn last_action(&self) -> &[f32] {
        self.ctl.last_action()
    }

    pub fn policy_steps(&self) -> u64 {
        self.ctl.policy_steps()
    }

    /// One physics step (and a policy step on every `decimation`-th). Returns true when the policy ran.
    pub fn tick(&mut self) -> bool {
        self.plant.apply_command(&self.cmd);
        self.plant.step();
        self.ticks += 1;
        self.plant.write_state(&mut self.state);
        let s = &self.state;
        let input = ObservationInput {
            base_lin_vel: s.base_lin_vel,
            base_ang_vel: s.base_ang_vel,
            projected_gravity: s.projected_gravity,
            imu_quat: s.imu_quat,
            q: s.q,
            dq: s.dq,
            root_pos: s.root_pos,
            root_quat: s.root_quat,
            velocity_command: self.velocity_command.map(|v| v as f32),
            // The gait clock counts physics steps (t = dt × steps, as in the reference loop).
            time_s: self.ticks as f64 * self.plant.timestep(),
            ..ObservationInput::default()
        };
        let ran = self.ctl.step(&input, &mut self.out);
        if ran {
            for i in 0..NUM_JOINTS {
                if self.driven[i] {
                    self.cmd.q[i] = self.out.q_target[i];
                    self.cmd.kp[i] = self.out.kp[i];
                    self.cmd.kd[i] = self.out.kd[i];
                }
            }
            self.cmd.header.seq += 1;
        }
        ran
    }
}

/// One segment of a walking schedule: hold `command` for `seconds`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    pub seconds: f64,
    pub command: [f64; 3],
}

/// What a walk did. Distances from the pelvis (ground truth), world frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WalkReport {
    /// Pelvis z < 0.5 m or tilt > 60° at any step (the reference study's criterion).
    pub fell: bool,
    pub fall_time_s: Option<f64>,
    pub min_pelvis_z_m: f64,
    pub max_tilt_deg: f64,
    /// Pelvis xy displacement from the first policy step to the end of the first segment (the reference
    /// study's `disp_cmd_xy`).
    pub displacement_m: [f64; 2],
    /// Unwrapped pelvis yaw change over the same interval, rad.
    pub yaw_change_rad: f64,
    /// xy distance moved during the later segments (e.g. the stop after walking), m.
    pub stop_drift_m: f64,
    /// Final pelvis pose: x, y, yaw.
    pub final_pose: [f64; 3],
    /// Physics steps and policy steps taken.
    pub steps: u64,
    pub policy_steps: u64,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    /// Simulated seconds per wall-clock second.
    pub realtime_factor: f64,
    /// Contacts of robot bodies other than the feet seen during the run (steps with any).
    pub non_foot_contact_steps: u64,
}

/// Running statistics of a walk, updated every step.
#[derive(Debug, Clone)]
pub struct WalkMonitor {
    min_z: f64,
    max_tilt: f64,
    fall: Option<f64>,
    yaw_unwrapped: f64,
    last_yaw: f64,
    non_foot: u64,
}

impl WalkMonitor {
    pub fn new(plant: &MujocoPlant) -> Self {
        let (p, q) = plant.root_pose();
        let yaw = quat_yaw(&q);
        WalkMonitor {
            min_z: p[2],
            max_tilt: quat_tilt(&q),
            fall: None,
            yaw_unwrapped: yaw,
            last_yaw: yaw,
            non_foot: 0,
        }
    }

    pub fn update(&mut self, plant: &MujocoPlant) {
        let (p, q) = plant.root_pose();
        let tilt = quat_tilt(&q);
        self.min_z = self.min_z.min(p[2]);
        self.max_tilt = self.max_tilt.max(tilt);
        if self.fall.is_none() && (p[2] < 0.5 || tilt > 60f64.to_radians()) {
            self.fall = Some(plant.time());
        }
        let yaw = quat_yaw(&q);
        let mut d = yaw - self.last_yaw;
        d -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        self.yaw_unwrapped += d;
        self.last_yaw = yaw;
        if plant.contacts().other_robot > 0 {
            self.non_foot += 1;
        }
    }

    /// x, y, unwrapped yaw.
    pub fn pose(&self, plant: &MujocoPlant) -> [f64; 3] {
        let (p, _) = plant.root_pose();
        [p[0], p[1], self.yaw_unwrapped]
    }

    pub fn fell(&self) -> bool {
        self.fall.is_some()
    }
}

/// Walk through `schedule` and measure. Lockstep runs as fast as the CPU allows; real time paces every physics
/// step to the wall clock.
pub fn run_schedule(walker: &mut Walker, schedule: &[Segment], mode: Mode) -> WalkReport {
    let t0 = Instant::now();
    let dt = walker.plant.timestep();
    let mut pacer = (mode == Mode::RealTime).then(|| Pacer::new(Duration::from_secs_f64(dt)));
    let mut mon = WalkMonitor::new(&walker.plant);
    let steps0 = walker.plant.tick();
    let ps0 = walker.policy_steps();
    let mut start: Option<[f64; 3]> = None;
    let mut end_first: Option<[f64; 3]> = None;
    for (k, seg) in schedule.iter().enumerate() {
        walker.velocity_command = seg.command;
        let n = (seg.seconds / dt).round() as u64;
        for _ in 0..n {
            if let Some(p) = pacer.as_mut() {
                p.wait();
            }
            let ran = walker.tick();
            mon.update(&walker.plant);
            if ran && start.is_none() {
                start = Some(mon.pose(&walker.plant));
            }
        }
        if k == 0 {
            end_first = Some(mon.pose(&walker.plant));
        }
    }
    let fin = mon.pose(&walker.plant);
    let start = start.unwrap_or(fin);
    let end_first = end_first.unwrap_or(fin);
    let steps = walker.plant.tick() - steps0;
    let wall = t0.elapsed().as_secs_f64();
    let sim = steps as f64 * dt;
    WalkReport {
        fell: mon.fell(),
        fall_time_s: mon.fall,
        min_pelvis_z_m: mon.min_z,
        max_tilt_deg: mon.max_tilt.to_degrees(),
        displacement_m: [end_first[0] - start[0], end_first[1] - start[1]],
        yaw_change_rad: end_first[2] - start[2],
        stop_drift_m: (fin[0] - end_first[0]).hypot(fin[1] - end_first[1]),
        final_pose: fin,
        steps,
        policy_steps: walker.policy_steps() - ps0,
        sim_seconds: sim,
        wall_seconds: wall,
        realtime_factor: if wall > 0.0 {
            sim / wall
        } else {
            f64::INFINITY
        },
        non_foot_contact_steps: mon.non_foot,
    }
}
