//! The control core: mode machine, built-in controllers (damping, stand-up, hold/follow pose), the slot for a
//! learned policy, and the safety layer. Allocation-free after construction.

use ipc_schemas::{
    mode_reason, ControlMode, ControlStatus, Goal, JointCommand, ObjectState, RobotState,
    SafetyOverride, NUM_JOINTS,
};

use crate::config::{ConfigError, ControlConfig, Resolved};
use crate::safety;

/// Everything a controller may read in one tick.
#[derive(Clone, Copy)]
pub struct TickInput<'a> {
    pub now_ns: u64,
    pub tick: u64,
    pub state: &'a RobotState,
    pub goal: Option<&'a Goal>,
    pub object: Option<&'a ObjectState>,
}

/// Time constant of the base-velocity low-pass that decides stationarity under a policy, s.
const POLICY_STATIONARY_TAU_S: f32 = 1.0;

/// Joint targets and gains, SDK order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartPose {
    pub q: [f32; NUM_JOINTS],
    pub kp: [f32; NUM_JOINTS],
    pub kd: [f32; NUM_JOINTS],
}

/// A controller failure; the core falls back to damping and reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerFault {
    pub reason: &'static str,
}

/// A controller that can drive the joints (the policy controller implements this).
pub trait Controller: Send {
    fn name(&self) -> &'static str;
    /// Called when the controller becomes active (reset recurrent state, history, phase).
    fn enter(&mut self, input: &TickInput);
    /// Writes q, dq, kp, kd and tau_ff of `cmd`. Must not allocate, lock or block.
    fn tick(&mut self, input: &TickInput, cmd: &mut JointCommand) -> Result<(), ControllerFault>;
    /// The pose and gains the stand-up should end in so that the controller takes over without a jump (a walking
    /// policy's default pose with its gains, as the robot's own deploy loop does); `None`: the configured
    /// default pose with the hold gains.
    fn start_pose(&self) -> Option<StartPose> {
        None
    }
    /// Whether the controller drives the joints toward the goal's joint targets (false for a velocity-commanded
    /// walking policy, which follows only the goal's root).
    fn tracks_goal_joints(&self) -> bool {
        true
    }
    /// Carrying: another controller drives the waist and arms (holding an object) and the walk is slower. A walking
    /// policy then sees them at its default pose, at rest, as when it was trained, and scales its speed limits by
    /// `speed_scale`; a controller that does not walk ignores it.
    fn set_carrying(&mut self, _carrying: bool, _speed_scale: f32) {}
    /// Still realising the current goal (see [`ControlStatus::goal_in_progress`]); a controller that only follows
    /// the goal (a walking policy, a pose hold) never is.
    fn goal_in_progress(&self) -> bool {
        false
    }
    /// Grasps the controller gave up because the object left the hands without a release (a controller that
    /// never holds anything: 0).
    fn grasps_lost(&self) -> u32 {
        0
    }
}

/// A mode transition, reported to a non-real-time thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModeEvent {
    pub tick: u64,
    pub from: ControlMode,
    pub to: ControlMode,
    pub reason: u32,
}

impl ModeEvent {
    pub fn reason_name(&self) -> &'static str {
        ipc_schemas::ModeReason::try_from(self.reason)
            .map_or("unknown", ipc_schemas::ModeReason::describe)
    }
}

/// The control core.
pub struct ControlCore {
    cfg: Resolved,
    mode: ControlMode,
    reason: u32,
    tick: u64,
    cmd: JointCommand,
    prev_q: [f32; NUM_JOINTS],
    last_q_meas: [f32; NUM_JOINTS],
    goal: Option<Goal>,
    standup_from: [f32; NUM_JOINTS],
    standup_t0: u64,
    hold_target: [f32; NUM_JOINTS],
    policy: Option<Box<dyn Controller>>,
    /// Damping latched by an override or a fault, until cleared on purpose.
    latched: bool,
    events: Option<rtrb::Producer<ModeEvent>>,
    events_dropped: u64,
    stationary_ticks: u64,
    /// Consecutive ticks with the base tilted beyond the fall limit.
    tilted_ticks: u64,
    /// Low-passed horizontal base velocity (body frame), for stationarity under a walking policy, and the
    /// filter's per-tick gain (resolved at start-up).
    base_vel_filt: [f32; 2],
    base_vel_alpha: f32,
    /// The policy follows only the goal's root, not its joint targets (resolved at start-up).
    policy_ignores_goal_joints: bool,
    interventions: u64,
    rejected_goals: u64,
    last_override_seq: u64,
    state_age_us: u32,
    /// The mode interrupted by stale state and the tick it went stale, for a short-stall resume.
    stale_from: Option<(ControlMode, u64)>,
}

impl ControlCore {
    /// Builds the core; `events` receives mode transitions (optional), `policy` is the learned controller entered
    /// after stand-up (optional: without it the robot holds / follows keyframe poses).
    pub fn new(
        cfg: &ControlConfig,
        policy: Option<Box<dyn Controller>>,
        events: Option<rtrb::Producer<ModeEvent>>,
    ) -> Result<Self, ConfigError> {
        let mut cfg = cfg.resolve()?;
        if let Some(sp) = policy.as_ref().and_then(|p| p.start_pose()) {
            // With a policy the loop never holds keyframe poses: the stand-up ends in the policy's own pose.
            for i in 0..NUM_JOINTS {
                cfg.default_q[i] = sp.q[i].clamp(cfg.lower[i], cfg.upper[i]);
                cfg.hold_kp[i] = sp.kp[i].clamp(0.0, cfg.max_kp);
                cfg.hold_kd[i] = sp.kd[i].clamp(0.0, cfg.max_kd);
            }
        }
        let policy_ignores_goal_joints = policy.as_ref().is_some_and(|p| !p.tracks_goal_joints());
        Ok(Self {
            mode: ControlMode::Damping,
            reason: mode_reason::STARTUP,
            tick: 0,
            cmd: JointCommand {
                mode: ControlMode::Damping as u32,
                kd: cfg.damping_kd,
                ..Default::default()
            },
            prev_q: cfg.default_q,
            last_q_meas: cfg.default_q,
            goal: None,
            standup_from: cfg.default_q,
            standup_t0: 0,
            hold_target: cfg.default_q,
            policy,
            latched: false,
            events,
            events_dropped: 0,
            stationary_ticks: 0,
            tilted_ticks: 0,
            base_vel_filt: [0.0; 2],
            base_vel_alpha: (cfg.dt / POLICY_STATIONARY_TAU_S).min(1.0),
            policy_ignores_goal_joints,
            interventions: 0,
            rejected_goals: 0,
            last_override_seq: 0,
            state_age_us: 0,
            stale_from: None,
            cfg,
        })
    }

    pub fn mode(&self) -> ControlMode {
        self.mode
    }

    pub fn mode_reason(&self) -> u32 {
        self.reason
    }

    pub fn command(&self) -> &JointCommand {
        &self.cmd
    }

    pub fn current_goal(&self) -> Option<&Goal> {
        self.goal.as_ref()
    }

    pub fn interventions(&self) -> u64 {
        self.interventions
    }

    /// Grasps the installed controller gave up (see [`Controller::grasps_lost`]).
    pub fn grasps_lost(&self) -> u32 {
        self.policy.as_ref().map_or(0, |p| p.grasps_lost())
    }

    pub fn rejected_goals(&self) -> u64 {
        self.rejected_goals
    }

    pub fn resolved(&self) -> &Resolved {
        &self.cfg
    }

    pub fn period_ns(&self) -> u64 {
        self.cfg.period_ns
    }

    pub fn status_every(&self) -> u64 {
        self.cfg.status_every
    }

    fn set_mode(&mut self, to: ControlMode, reason: u32) {
        if to == self.mode {
            return;
        }
        self.report(to, reason);
        self.mode = to;
        self.reason = reason;
    }

    /// Hands a mode event to the non-real-time side (counted when its ring is full).
    fn report(&mut self, to: ControlMode, reason: u32) {
        let ev = ModeEvent {
            tick: self.tick,
            from: self.mode,
            to,
            reason,
        };
        if let Some(p) = self.events.as_mut() {
            if p.push(ev).is_err() {
                self.events_dropped += 1;
            }
        }
    }

    /// Stays in damping for a new reason, and says so (an event from damping to damping).
    fn stay_damped_for(&mut self, reason: u32) {
        self.report(self.mode, reason);
        self.reason = reason;
    }

    fn start_standup(&mut self, q_meas: &[f32; NUM_JOINTS], reason: u32) {
        self.standup_from = *q_meas;
        self.standup_t0 = self.tick;
        self.set_mode(ControlMode::StandUp, reason);
    }

    /// One control tick. `state` is the latest robot state (None until one arrived), `goal` the latest goal,
    /// `object` the latest object state, `override_msg` the latest supervisor/operator override.
    pub fn tick(
        &mut self,
        now_ns: u64,
        state: Option<&RobotState>,
        goal: Option<&Goal>,
        object: Option<&ObjectState>,
        override_msg: Option<&SafetyOverride>,
    ) -> &JointCommand {
        self.tick += 1;

        // Goals: keep the last valid one; refuse non-finite ones (counted, never half-applied).
        if let Some(g) = goal {
            let is_new = self
                .goal
                .map(|cur| cur.goal_id != g.goal_id)
                .unwrap_or(true);
            if is_new && g.goal_id != 0 {
                if g.is_finite() {
                    self.goal = Some(*g);
                } else if self.rejected_goals == 0
                    || self.goal.map(|c| c.goal_id).unwrap_or(0) != g.goal_id
                {
                    self.rejected_goals += 1;
                }
            }
        }

        // Overrides: damping latches; a Passive override clears the latch on purpose.
        if let Some(o) = override_msg {
            if o.header.seq != self.last_override_seq {
                self.last_override_seq = o.header.seq;
                if o.mode == ControlMode::Damping as u32 {
                    self.latched = true;
                    self.set_mode(ControlMode::Damping, mode_reason::OPERATOR);
                } else if o.mode == ControlMode::Passive as u32 && self.latched {
                    self.latched = false;
                }
            }
        }

        // State freshness decides everything else.
        let fresh = match state {
            Some(s) => {
                let age = now_ns.saturating_sub(s.header.stamp_ns);
                self.state_age_us = (age / 1000).min(u32::MAX as u64) as u32;
                age <= self.cfg.state_stale_ns && s.is_finite() && s.header.seq != 0
            }
            None => false,
        };
        let state = match (fresh, state) {
            (true, Some(s)) => s,
            _ => {
                if self.mode != ControlMode::Damping {
                    let reason = match state {
                        Some(s) if !s.is_finite() => mode_reason::NON_FINITE,
                        _ => mode_reason::STATE_STALE,
                    };
                    if reason == mode_reason::STATE_STALE && !self.latched {
                        self.stale_from = Some((self.mode, self.tick));
                    }
                    self.set_mode(ControlMode::Damping, reason);
                } else if self.reason == mode_reason::STARTUP
                    || self.reason == mode_reason::STATE_RECOVERED
                {
                    self.reason = mode_reason::STATE_STALE;
                }
                let q = self.last_q_meas;
                safety::write_damping(&self.cfg, &q, &mut self.cmd);
                self.finish(state);
                return &self.cmd;
            }
        };
        self.last_q_meas = state.q;

        let goal_now = self.goal;
        let input = TickInput {
            now_ns,
            tick: self.tick,
            state,
            goal: goal_now.as_ref(),
            object,
        };

        // Leave damping when allowed: after start-up or after the state recovered. A short stall resumes the
        // interrupted hold / policy from the measured pose (the robot is still where it was); a long one, or one
        // that interrupted the stand-up, stands up again from scratch.
        let resume = self.stale_from.take();
        if self.mode == ControlMode::Damping
            && !self.latched
            && self.cfg.auto_standup
            && matches!(
                self.reason,
                mode_reason::STARTUP | mode_reason::STATE_STALE | mode_reason::STATE_RECOVERED
            )
        {
            if self.tilted_past_fall_limit(state) {
                // A robot lying on the floor (at start-up, or after a fall while the state was stale): the
                // stand-up's interpolation and the policy would only thrash its limbs against the floor.
                self.latched = true;
                self.stay_damped_for(mode_reason::FALLEN);
            } else {
                match resume {
                    Some((prev @ (ControlMode::HoldPose | ControlMode::Policy), t0))
                        if self.tick - t0 <= self.cfg.resume_window_ticks =>
                    {
                        self.hold_target = state.q;
                        self.prev_q = state.q;
                        self.set_mode(prev, mode_reason::STATE_RECOVERED);
                    }
                    Some((ControlMode::StandUp, t0))
                        if self.tick - t0 <= self.cfg.resume_window_ticks =>
                    {
                        // Continue the same interpolation, shifted by the stall (the plant was damped meanwhile).
                        self.standup_t0 += self.tick - t0;
                        self.prev_q = state.q;
                        self.set_mode(ControlMode::StandUp, mode_reason::STATE_RECOVERED);
                    }
                    _ => self.start_standup(&state.q, mode_reason::STATE_RECOVERED),
                }
            }
        }

        self.watch_for_fall(state);

        match self.mode {
            ControlMode::Damping | ControlMode::Passive => {
                safety::write_damping(&self.cfg, &state.q, &mut self.cmd);
            }
            ControlMode::StandUp => {
                let n = self.cfg.standup_ticks.max(1);
                let k = (self.tick - self.standup_t0).min(n);
                let a = k as f32 / n as f32;
                for i in 0..NUM_JOINTS {
                    self.cmd.q[i] =
                        self.standup_from[i] + a * (self.cfg.default_q[i] - self.standup_from[i]);
                }
                self.write_hold_gains();
                if k >= n {
                    self.hold_target = self.cmd.q;
                    if self.policy.is_some() {
                        self.set_mode(ControlMode::Policy, mode_reason::STAND_UP_DONE);
                        if let Some(p) = self.policy.as_mut() {
                            p.enter(&input);
                        }
                    } else {
                        self.set_mode(ControlMode::HoldPose, mode_reason::STAND_UP_DONE);
                    }
                }
            }
            ControlMode::HoldPose => {
                let target = match self.goal.as_ref() {
                    Some(g) => g.q,
                    None => self.cfg.default_q,
                };
                let step = self.cfg.hold_step;
                for (i, tgt) in target.iter().enumerate() {
                    // Goals outside the limits are followed up to the limit (the safety layer clamps too).
                    let t = tgt.clamp(self.cfg.lower[i], self.cfg.upper[i]);
                    let d = (t - self.hold_target[i]).clamp(-step, step);
                    self.hold_target[i] += d;
                    self.cmd.q[i] = self.hold_target[i];
                }
                self.write_hold_gains();
            }
            ControlMode::Policy => {
                let res = match self.policy.as_mut() {
                    Some(p) => p.tick(&input, &mut self.cmd),
                    None => Err(ControllerFault {
                        reason: "no policy",
                    }),
                };
                self.cmd.mode = ControlMode::Policy as u32;
                if res.is_err() {
                    self.latched = true;
                    self.set_mode(ControlMode::Damping, mode_reason::POLICY_FAULT);
                    safety::write_damping(&self.cfg, &state.q, &mut self.cmd);
                }
            }
        }
        if self.mode != ControlMode::Damping {
            self.cmd.mode = self.mode as u32;
        }

        let prev = self.prev_q;
        let outcome = safety::apply(&self.cfg, &mut self.cmd, &prev, &state.q);
        if outcome.replaced_by_damping {
            self.interventions += 1;
            self.latched = true;
            self.set_mode(ControlMode::Damping, mode_reason::NON_FINITE);
        } else if outcome.clamped > 0 {
            self.interventions += 1;
        }
        if self.mode == ControlMode::HoldPose {
            // Keep the interpolator where the safety layer actually put the target.
            self.hold_target = self.cmd.q;
        }
        self.update_stationary(state);
        self.finish(Some(state));
        &self.cmd
    }

    fn write_hold_gains(&mut self) {
        self.cmd.kp = self.cfg.hold_kp;
        self.cmd.kd = self.cfg.hold_kd;
        self.cmd.dq = [0.0; NUM_JOINTS];
        self.cmd.tau_ff = [0.0; NUM_JOINTS];
    }

    fn finish(&mut self, state: Option<&RobotState>) {
        self.prev_q = self.cmd.q;
        self.cmd.goal_id = self.goal.map(|g| g.goal_id).unwrap_or(0);
        self.cmd.state_seq = state.map(|s| s.header.seq).unwrap_or(0);
        if self.mode == ControlMode::Damping {
            self.cmd.mode = ControlMode::Damping as u32;
        }
    }

    /// A robot that fell is damped, latched: a walking policy or a pose hold driving the joints of a robot on the
    /// floor thrashes its limbs against it (the stand-up is not a get-up controller, so nothing resumes on its
    /// own). The tilt is the pelvis IMU's, from its projected gravity (upright: (0, 0, −1)); a backend that sends
    /// no gravity (a zero vector) is never judged fallen by it.
    fn watch_for_fall(&mut self, s: &RobotState) {
        if !matches!(self.mode, ControlMode::HoldPose | ControlMode::Policy) {
            self.tilted_ticks = 0;
            return;
        }
        if self.tilted_past_fall_limit(s) {
            self.tilted_ticks += 1;
        } else {
            self.tilted_ticks = 0;
        }
        if self.tilted_ticks >= self.cfg.fall_ticks {
            self.tilted_ticks = 0;
            self.latched = true;
            self.set_mode(ControlMode::Damping, mode_reason::FALLEN);
        }
    }

    fn tilted_past_fall_limit(&self, s: &RobotState) -> bool {
        let g = s.projected_gravity;
        let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        n > 0.5 && -g[2] < self.cfg.fall_cos_tilt * n
    }

    fn update_stationary(&mut self, s: &RobotState) {
        let v = s.base_lin_vel;
        // A walking policy keeps stepping in place (joints and pelvis sway) while the robot stays where it is: under
        // a policy, "stationary" is the base's mean horizontal velocity — low-passed over about a second, several
        // steps — not its instantaneous joint and base speeds.
        let a = self.base_vel_alpha;
        for k in 0..2 {
            self.base_vel_filt[k] += a * (v[k] - self.base_vel_filt[k]);
        }
        let still = if self.mode == ControlMode::Policy {
            let f = self.base_vel_filt;
            (f[0] * f[0] + f[1] * f[1]).sqrt() < self.cfg.stationary_base_speed
        } else {
            let joint_still =
                s.dq.iter()
                    .all(|v| v.abs() < self.cfg.stationary_joint_speed);
            joint_still
                && (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() < self.cfg.stationary_base_speed
        };
        if still {
            self.stationary_ticks += 1;
        } else {
            self.stationary_ticks = 0;
        }
    }

    /// Fills the non-statistics part of a status message (mode, goal errors, stationary flag).
    pub fn fill_status(
        &self,
        state: Option<&RobotState>,
        object: Option<&ObjectState>,
        st: &mut ControlStatus,
    ) {
        st.mode = self.mode as u32;
        st.mode_reason = self.reason;
        st.goal_id = self.goal.map(|g| g.goal_id).unwrap_or(0);
        st.stationary = (self.stationary_ticks >= self.cfg.stationary_ticks) as u8;
        st.safety_interventions = self.interventions;
        st.state_age_us = self.state_age_us;
        st.root_err_m = f32::NAN;
        st.joint_rmse_rad = f32::NAN;
        st.object_err_m = f32::NAN;
        st.joint_goal_untracked =
            (self.mode == ControlMode::Policy && self.policy_ignores_goal_joints) as u8;
        st.goal_in_progress = (self.mode == ControlMode::Policy
            && self.policy.as_ref().is_some_and(|p| p.goal_in_progress()))
            as u8;
        if let (Some(g), Some(s)) = (self.goal.as_ref(), state) {
            st.root_err_m = dist(&g.root_pos, &s.root_pos);
            let mut se = 0.0;
            for i in 0..NUM_JOINTS {
                let d = g.q[i] - s.q[i];
                se += d * d;
            }
            st.joint_rmse_rad = (se / NUM_JOINTS as f32).sqrt();
            if g.has_object != 0 {
                if let Some(o) = object.filter(|o| o.valid != 0) {
                    st.object_err_m = dist(&g.object_pos, &o.pos);
                }
            }
        }
    }
}

fn dist(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_schemas::Header;

    fn state(seq: u64, stamp: u64, q: [f32; NUM_JOINTS]) -> RobotState {
        RobotState {
            header: Header {
                seq,
                stamp_ns: stamp,
                source: 0,
                _reserved: 0,
            },
            q,
            imu_quat: [1.0, 0.0, 0.0, 0.0],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            projected_gravity: [0.0, 0.0, -1.0],
            ..Default::default()
        }
    }

    fn core() -> ControlCore {
        let cfg = ControlConfig {
            standup_seconds: 0.2,
            ..Default::default()
        };
        ControlCore::new(&cfg, None, None).unwrap()
    }

    const MS: u64 = 1_000_000;

    /// Body-frame gravity of a base pitched by `deg` from upright.
    fn tilted(deg: f32) -> [f32; 3] {
        let (s, c) = deg.to_radians().sin_cos();
        [s, 0.0, -c]
    }

    #[test]
    fn a_base_tilted_past_the_fall_limit_for_a_tenth_of_a_second_is_a_fall_and_damping_stays_latched(
    ) {
        let mut c = core();
        let q0 = [0.0f32; NUM_JOINTS];
        let mut t = 0;
        let mut k = 0;
        let mut tick = |c: &mut ControlCore, g: [f32; 3]| {
            k += 1;
            t += 2 * MS;
            let mut s = state(k, t, q0);
            s.projected_gravity = g;
            *c.tick(t, Some(&s), None, None, None)
        };
        for _ in 0..200 {
            tick(&mut c, [0.0, 0.0, -1.0]);
        }
        assert_eq!(c.mode(), ControlMode::HoldPose);
        // A deep crouch, and a tilt past the limit shorter than the hold time, are no fall.
        for _ in 0..500 {
            tick(&mut c, tilted(55.0));
        }
        for _ in 0..49 {
            tick(&mut c, tilted(70.0));
        }
        tick(&mut c, tilted(30.0));
        assert_eq!(c.mode(), ControlMode::HoldPose);
        // 50 ticks (0.1 s at 500 Hz) past 60°: damping, for that reason.
        for i in 1..=50 {
            let cmd = tick(&mut c, tilted(70.0));
            if i < 50 {
                assert_eq!(c.mode(), ControlMode::HoldPose, "tick {i}");
            } else {
                assert_eq!(cmd.mode, ControlMode::Damping as u32);
                assert!(cmd.kp.iter().all(|&kp| kp == 0.0));
            }
        }
        assert_eq!(c.mode_reason(), mode_reason::FALLEN);
        // Upright again (picked up), the robot stays damped: nothing stands it up on its own.
        for _ in 0..2000 {
            tick(&mut c, [0.0, 0.0, -1.0]);
        }
        assert_eq!(c.mode(), ControlMode::Damping);
        assert_eq!(c.mode_reason(), mode_reason::FALLEN);
    }

    #[test]
    fn a_backend_that_sends_no_gravity_is_never_judged_fallen_and_the_stand_up_ignores_the_tilt() {
        let mut c = core();
        let q0 = [0.0f32; NUM_JOINTS];
        for k in 1..=400u64 {
            let mut s = state(k, 2 * k * MS, q0);
            // The stand-up (ticks 2..101) runs tilted; after it, a vector too short to be gravity (a zero one, or
            // this, pointing sideways, which the tilt test alone would call a fall).
            s.projected_gravity = match k {
                1 => [0.0, 0.0, -1.0],
                2..=101 => tilted(80.0),
                _ => [0.1, 0.0, 0.0],
            };
            c.tick(2 * k * MS, Some(&s), None, None, None);
        }
        assert_eq!(c.mode(), ControlMode::HoldPose);
    }

    #[test]
    fn a_robot_lying_on_the_floor_is_not_stood_up_at_start_up_nor_after_a_stale_state() {
        let lying = |k: u64| {
            let mut s = state(k, 2 * k * MS, [0.0; NUM_JOINTS]);
            s.projected_gravity = tilted(85.0);
            s
        };
        // Start-up: damping, for that reason, latched.
        let mut c = core();
        for k in 1..=300u64 {
            c.tick(2 * k * MS, Some(&lying(k)), None, None, None);
        }
        assert_eq!(c.mode(), ControlMode::Damping);
        assert_eq!(c.mode_reason(), mode_reason::FALLEN);
        // Holding, then the state goes stale while the robot falls: fresh again, it is lying, so no resume.
        let mut c = core();
        for k in 1..=200u64 {
            c.tick(
                2 * k * MS,
                Some(&state(k, 2 * k * MS, [0.0; NUM_JOINTS])),
                None,
                None,
                None,
            );
        }
        assert_eq!(c.mode(), ControlMode::HoldPose);
        let old = state(200, 400 * MS, [0.0; NUM_JOINTS]);
        for k in 201..=220u64 {
            c.tick(2 * k * MS + 50 * MS, Some(&old), None, None, None);
        }
        assert_eq!(c.mode_reason(), mode_reason::STATE_STALE);
        let mut s = lying(221);
        s.header.stamp_ns = 2 * 221 * MS + 50 * MS;
        c.tick(s.header.stamp_ns, Some(&s), None, None, None);
        assert_eq!(c.mode(), ControlMode::Damping);
        assert_eq!(c.mode_reason(), mode_reason::FALLEN);
    }

    #[test]
    fn a_fall_limit_outside_20_to_90_degrees_is_refused_by_name() {
        for (deg, s) in [(10.0, 0.1), (95.0, 0.1), (f64::NAN, 0.1), (60.0, -1.0)] {
            let cfg = ControlConfig {
                fall_tilt_deg: deg,
                fall_seconds: s,
                ..Default::default()
            };
            let e = ControlCore::new(&cfg, None, None).err().expect("refused");
            assert!(e.to_string().contains("fall_"), "{e}");
        }
    }

    #[test]
    fn without_any_state_the_core_commands_damping() {
        let mut c = core();
        let cmd = *c.tick(10 * MS, None, None, None, None);
        assert_eq!(cmd.mode, ControlMode::Damping as u32);
        assert!(cmd.kp.iter().all(|&k| k == 0.0));
        assert!(cmd.kd.iter().all(|&k| k > 0.0));
    }

    #[test]
    fn a_fresh_state_starts_the_stand_up_from_the_measured_pose_and_ends_at_the_default_pose() {
        let mut c = core();
        let q0 = [0.0f32; NUM_JOINTS];
        let mut t = 0;
        let mut last = JointCommand::default();
        for k in 1..=200u64 {
            t += 2 * MS;
            last = *c.tick(t, Some(&state(k, t, q0)), None, None, None);
            if k == 1 {
                assert_eq!(c.mode(), ControlMode::StandUp);
            }
        }
        assert_eq!(c.mode(), ControlMode::HoldPose);
        let def = c.resolved().default_q;
        for i in 0..NUM_JOINTS {
            assert!((last.q[i] - def[i]).abs() < 1e-5, "joint {i}");
        }
    }

    #[test]
    fn a_stale_state_switches_to_damping_and_recovery_resumes_or_stands_up_by_stall_length() {
        let mut c = core();
        let q0 = c.resolved().default_q;
        let mut t = 0;
        for k in 1..=150u64 {
            t += 2 * MS;
            c.tick(t, Some(&state(k, t, q0)), None, None, None);
        }
        assert_eq!(c.mode(), ControlMode::HoldPose);
        let old = state(150, t, q0);
        t += 30 * MS; // older than the 20 ms staleness limit
        c.tick(t, Some(&old), None, None, None);
        assert_eq!(c.mode(), ControlMode::Damping);
        assert_eq!(c.mode_reason(), mode_reason::STATE_STALE);
        t += 2 * MS;
        c.tick(t, Some(&state(151, t, q0)), None, None, None);
        assert_eq!(
            c.mode(),
            ControlMode::HoldPose,
            "a short stall resumes the hold from the measured pose"
        );
        // A stall longer than the resume window stands up again from scratch.
        let old = state(151, t, q0);
        for _ in 0..300 {
            t += 2 * MS; // 600 ms of stale state
            c.tick(t, Some(&old), None, None, None);
        }
        assert_eq!(c.mode(), ControlMode::Damping);
        t += 2 * MS;
        c.tick(t, Some(&state(152, t, q0)), None, None, None);
        assert_eq!(c.mode(), ControlMode::StandUp);
    }

    #[test]
    fn a_nan_in_the_state_is_treated_as_unusable_and_gives_damping() {
        let mut c = core();
        let mut q = c.resolved().default_q;
        let t = 2 * MS;
        c.tick(t, Some(&state(1, t, q)), None, None, None);
        q[4] = f32::NAN;
        let cmd = *c.tick(2 * t, Some(&state(2, 2 * t, q)), None, None, None);
        assert_eq!(cmd.mode, ControlMode::Damping as u32);
        assert_eq!(c.mode_reason(), mode_reason::NON_FINITE);
        assert!(cmd.is_finite());
    }

    #[test]
    fn hold_pose_follows_the_goal_at_the_configured_speed_and_keeps_it_when_goals_stop() {
        let mut c = core();
        let q0 = c.resolved().default_q;
        let mut t = 0;
        let mut k = 0;
        for _ in 0..120 {
            k += 1;
            t += 2 * MS;
            c.tick(t, Some(&state(k, t, q0)), None, None, None);
        }
        let mut goal = Goal {
            goal_id: 7,
            q: q0,
            root_quat: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        goal.q[18] = q0[18] + 0.5; // left elbow
        k += 1;
        t += 2 * MS;
        let cmd = *c.tick(t, Some(&state(k, t, q0)), Some(&goal), None, None);
        let step = c.resolved().hold_step;
        assert!((cmd.q[18] - (q0[18] + step)).abs() < 1e-6);
        // The goal topic goes silent: the last valid goal is kept and reached.
        for _ in 0..1000 {
            k += 1;
            t += 2 * MS;
            c.tick(t, Some(&state(k, t, q0)), None, None, None);
        }
        assert!((c.command().q[18] - goal.q[18]).abs() < 1e-5);
        assert_eq!(c.command().goal_id, 7);
    }

    #[test]
    fn a_goal_with_nan_is_refused_and_the_previous_goal_stays() {
        let mut c = core();
        let q0 = c.resolved().default_q;
        let t = 2 * MS;
        let good = Goal {
            goal_id: 1,
            q: q0,
            root_quat: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        c.tick(t, Some(&state(1, t, q0)), Some(&good), None, None);
        let mut bad = good;
        bad.goal_id = 2;
        bad.q[0] = f32::NAN;
        c.tick(2 * t, Some(&state(2, 2 * t, q0)), Some(&bad), None, None);
        assert_eq!(c.current_goal().unwrap().goal_id, 1);
        assert_eq!(c.rejected_goals(), 1);
    }

    #[test]
    fn a_damping_override_latches_until_cleared_on_purpose() {
        let mut c = core();
        let q0 = c.resolved().default_q;
        let mut t = 2 * MS;
        c.tick(t, Some(&state(1, t, q0)), None, None, None);
        let o = SafetyOverride {
            header: Header {
                seq: 1,
                ..Default::default()
            },
            mode: 1,
            ..Default::default()
        };
        t += 2 * MS;
        c.tick(t, Some(&state(2, t, q0)), None, None, Some(&o));
        assert_eq!(c.mode(), ControlMode::Damping);
        for k in 3..50 {
            t += 2 * MS;
            c.tick(t, Some(&state(k, t, q0)), None, None, Some(&o));
        }
        assert_eq!(
            c.mode(),
            ControlMode::Damping,
            "stays latched while the override repeats"
        );
        let clear = SafetyOverride {
            header: Header {
                seq: 2,
                ..Default::default()
            },
            mode: 0,
            ..Default::default()
        };
        t += 2 * MS;
        c.tick(t, Some(&state(50, t, q0)), None, None, Some(&clear));
        // Cleared on purpose: the operator decides when to stand up again (the latch is gone, reason stays).
        assert!(!c.latched);
    }

    struct NanPolicy;
    impl Controller for NanPolicy {
        fn name(&self) -> &'static str {
            "nan"
        }
        fn enter(&mut self, _: &TickInput) {}
        fn tick(&mut self, _: &TickInput, cmd: &mut JointCommand) -> Result<(), ControllerFault> {
            cmd.q = [f32::NAN; NUM_JOINTS];
            Ok(())
        }
    }

    #[test]
    fn a_policy_that_outputs_nan_is_replaced_by_damping_and_latched() {
        let cfg = ControlConfig {
            standup_seconds: 0.1,
            ..Default::default()
        };
        let mut c = ControlCore::new(&cfg, Some(Box::new(NanPolicy)), None).unwrap();
        let q0 = c.resolved().default_q;
        let mut t = 0;
        for k in 1..=60u64 {
            t += 2 * MS;
            let cmd = *c.tick(t, Some(&state(k, t, q0)), None, None, None);
            assert!(cmd.is_finite());
        }
        assert_eq!(c.mode(), ControlMode::Damping);
        assert_eq!(c.mode_reason(), mode_reason::NON_FINITE);
        assert!(c.interventions() >= 1);
    }
}
