//! The learned policy as a controller of the core: runs `kino_policy::PolicyController` (which steps the network
//! every `decimation` ticks and holds targets in between), feeding it the latest state and goal, and turns its SDK-
//! order targets and gains into the joint command. Allocation-free per tick.
//!
//! For a velocity-commanded policy (the released G1 walking policy) the goal's root pose becomes a (vx, vy, wz)
//! command by pure pursuit in the base frame, within the configured command limits.

use ipc_schemas::geom::{quat_yaw_f32, to_heading_frame_f32, wrap_pi_f32};
use ipc_schemas::{Goal, JointCommand, RobotState, NUM_JOINTS};
use kino_policy::{ActionOutput, GoalInput, ObservationInput, PolicyController, SafetyStatus};

use crate::core::{Controller, ControllerFault, StartPose, TickInput};

/// Limits of the velocity command derived from the goal (m/s, m/s, rad/s), and the pursuit gains.
#[derive(Debug, Clone, Copy)]
pub struct VelocityLimits {
    pub vx: f32,
    pub vy: f32,
    pub wz: f32,
    /// Command per metre / radian of error.
    pub gain: f32,
}

impl VelocityLimits {
    /// The (vx, vy, wz) command toward the goal's root: proportional pursuit in the base frame (the goal is the
    /// next waypoint; the executive sends the path planner's goals one after the other), clamped to the limits.
    /// The one path follower of the workspace; allocation-free.
    pub fn command(&self, state: &RobotState, goal: &Goal) -> [f32; 3] {
        let ry = quat_yaw_f32(&state.root_quat);
        let [bx, by] = to_heading_frame_f32(
            ry,
            goal.root_pos[0] - state.root_pos[0],
            goal.root_pos[1] - state.root_pos[1],
        );
        [
            (self.gain * bx).clamp(-self.vx, self.vx),
            (self.gain * by).clamp(-self.vy, self.vy),
            (self.gain * wrap_pi_f32(quat_yaw_f32(&goal.root_quat) - ry)).clamp(-self.wz, self.wz),
        ]
    }
}

impl Default for VelocityLimits {
    fn default() -> Self {
        Self {
            vx: 0.5,
            vy: 0.3,
            wz: 0.5,
            gain: 1.0,
        }
    }
}

/// First SDK index of the waist; waist and arms (12..29) are another controller's while carrying.
const WAIST: usize = 12;

pub struct PolicyAdapter {
    ctl: PolicyController,
    input: ObservationInput,
    out: ActionOutput,
    /// Tick at which the policy was entered, and the loop period: the policy's clock counts loop ticks, as the
    /// reference loop counts physics steps — right in real time and in lockstep, where wall time runs faster.
    t0_tick: u64,
    tick_s: f64,
    limits: VelocityLimits,
    speed_scale: f32,
    carrying: bool,
}

impl PolicyAdapter {
    pub fn new(ctl: PolicyController, limits: VelocityLimits) -> Self {
        let c = ctl.policy().contract();
        let tick_s = c.policy_dt / f64::from(c.decimation.max(1));
        Self {
            ctl,
            input: ObservationInput::default(),
            out: ActionOutput::default(),
            t0_tick: 0,
            tick_s,
            limits,
            speed_scale: 1.0,
            carrying: false,
        }
    }
}

impl Controller for PolicyAdapter {
    fn name(&self) -> &'static str {
        "policy"
    }

    fn tracks_goal_joints(&self) -> bool {
        self.ctl
            .policy()
            .contract()
            .terms
            .iter()
            .any(|t| t.kind == kino_policy::TermKind::GoalJointPos)
    }

    fn start_pose(&self) -> Option<StartPose> {
        let d = self.ctl.default_output();
        Some(StartPose {
            q: d.q_target,
            kp: d.kp,
            kd: d.kd,
        })
    }

    fn set_carrying(&mut self, carrying: bool, speed_scale: f32) {
        self.carrying = carrying;
        self.speed_scale = if carrying {
            speed_scale.clamp(0.0, 1.0)
        } else {
            1.0
        };
    }

    fn enter(&mut self, input: &TickInput) {
        self.ctl.reset();
        self.t0_tick = input.tick;
    }

    fn tick(&mut self, t: &TickInput, cmd: &mut JointCommand) -> Result<(), ControllerFault> {
        let s = t.state;
        let i = &mut self.input;
        i.base_lin_vel = s.base_lin_vel;
        i.base_ang_vel = s.base_ang_vel;
        i.projected_gravity = s.projected_gravity;
        i.imu_quat = s.imu_quat;
        i.q = s.q;
        i.dq = s.dq;
        if self.carrying {
            // Waist and arms hold the object for another controller: the policy sees them where it keeps them.
            let d = self.ctl.default_output();
            i.q[WAIST..].copy_from_slice(&d.q_target[WAIST..]);
            i.dq[WAIST..].fill(0.0);
        }
        i.root_pos = s.root_pos;
        i.root_quat = s.root_quat;
        match t.object.filter(|o| o.valid != 0) {
            Some(o) => {
                i.object_pos = o.pos;
                i.object_quat = o.quat;
                i.object_valid = true;
            }
            None => i.object_valid = false,
        }
        i.velocity_command = [0.0; 3];
        match t.goal {
            Some(g) => {
                i.goal = GoalInput {
                    root_pos: g.root_pos,
                    root_quat: g.root_quat,
                    q: g.q,
                    object_pos: g.object_pos,
                    object_quat: g.object_quat,
                    has_object: g.has_object != 0,
                };
                let k = self.speed_scale;
                let lim = VelocityLimits {
                    vx: self.limits.vx * k,
                    vy: self.limits.vy * k,
                    wz: self.limits.wz * k,
                    ..self.limits
                };
                i.velocity_command = lim.command(s, g);
            }
            None => {
                i.goal = GoalInput {
                    q: s.q,
                    root_pos: s.root_pos,
                    root_quat: s.root_quat,
                    ..GoalInput::default()
                };
            }
        }
        i.time_s = t.tick.saturating_sub(self.t0_tick) as f64 * self.tick_s;
        self.ctl.step(&self.input, &mut self.out);
        if matches!(self.out.status, SafetyStatus::NonFinite) {
            return Err(ControllerFault {
                reason: "policy output is not finite",
            });
        }
        for j in 0..NUM_JOINTS {
            cmd.q[j] = self.out.q_target[j];
            cmd.kp[j] = self.out.kp[j];
            cmd.kd[j] = self.out.kd[j];
            cmd.dq[j] = 0.0;
            cmd.tau_ff[j] = 0.0;
        }
        Ok(())
    }
}
