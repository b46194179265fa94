//! The kinematic plant (see the crate docs for what it is and is not).

use ipc_schemas::geom::{quat_yaw_of, wrap_pi, yaw_quat_f32};
use ipc_schemas::{
    goal_kind, state_flags, ControlMode, Goal, JointCommand, ObjectState, RobotState, NUM_JOINTS,
};
use kino_robot::JOINTS;

/// Plant parameters.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Integration step, s (one step per control tick at 500 Hz).
    pub dt: f64,
    /// Viscous joint friction, N·m·s/rad.
    pub joint_friction: f64,
    /// Walking speed of the kinematic base, m/s, and its turning rate, rad/s.
    pub walk_speed: f64,
    pub turn_rate: f64,
    /// Speed at which the pelvis height follows the goal, m/s.
    pub height_speed: f64,
    /// Commands older than this make the backend apply damping on its own, ms.
    pub command_stale_ms: f64,
    /// Damping gain the backend applies on its own, N·m·s/rad.
    pub backend_damping_kd: f64,
    /// Initial root pose (x, y, z, yaw).
    pub root_start: [f64; 4],
    /// Object: centre (x, y, z), yaw, half-extents.
    pub object_pos: [f64; 3],
    pub object_yaw: f64,
    pub object_half_extents: [f64; 3],
    /// The object is attached when a holding keyframe is reached with the object within this distance of the
    /// keyframe's object pose, m.
    pub attach_distance: f64,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            dt: 0.002,
            joint_friction: 0.3,
            walk_speed: 0.6,
            turn_rate: 1.2,
            height_speed: 0.3,
            command_stale_ms: 50.0,
            backend_damping_kd: 2.0,
            root_start: [0.0, 0.0, 0.76, 0.0],
            object_pos: [1.5, 0.0, 0.15],
            object_yaw: 0.0,
            object_half_extents: [0.2, 0.15, 0.15],
            attach_distance: 0.12,
        }
    }
}

/// Effective inertia per joint about its axis, kg·m²: rotor armature plus a share of the distal links, chosen so the
/// PD gains of the G1's deploy configurations give well-damped 10–30 rad/s responses (a plant, not a model).
fn effective_inertia(i: usize) -> f64 {
    let link = match i {
        0..=2 | 6..=8 => 0.12,   // hips
        3 | 9 => 0.08,           // knees
        4 | 5 | 10 | 11 => 0.02, // ankles
        12..=14 => 0.15,         // waist
        15..=17 | 22..=24 => 0.03,
        18 | 25 => 0.015,
        _ => 0.004, // wrists
    };
    link + JOINTS[i].armature
}

/// The command check every backend applies (the backend guard's, in `kino_robot`).
pub use kino_robot::guard::CommandCheck;
use kino_robot::guard::CommandGuard;

/// The kinematic plant state.
#[derive(Debug, Clone)]
pub struct KinematicPlant {
    cfg: PlantConfig,
    inertia: [f64; NUM_JOINTS],
    q: [f64; NUM_JOINTS],
    dq: [f64; NUM_JOINTS],
    tau: [f64; NUM_JOINTS],
    root: [f64; 3],
    yaw: f64,
    root_vel_world: [f64; 3],
    yaw_rate: f64,
    cmd: JointCommand,
    /// Stale / invalid commands and the supervisor's override → damping, on simulated time (`tick × dt`).
    guard: CommandGuard,
    dt_ns: u64,
    goal: Option<Goal>,
    object_pos: [f64; 3],
    object_yaw: f64,
    /// Object pose relative to the root while attached (position in the root's yaw frame, yaw offset).
    attached: Option<([f64; 3], f64)>,
    tick: u64,
    backend_damping: bool,
}

impl KinematicPlant {
    /// Starts in the default (knees-bent) pose at `cfg.root_start`.
    pub fn new(cfg: PlantConfig) -> Self {
        let mut inertia = [0.0; NUM_JOINTS];
        for (i, v) in inertia.iter_mut().enumerate() {
            *v = effective_inertia(i);
        }
        let q = kino_robot::default_pose();
        Self {
            inertia,
            q,
            dq: [0.0; NUM_JOINTS],
            tau: [0.0; NUM_JOINTS],
            root: [cfg.root_start[0], cfg.root_start[1], cfg.root_start[2]],
            yaw: cfg.root_start[3],
            root_vel_world: [0.0; 3],
            yaw_rate: 0.0,
            cmd: JointCommand::default(),
            guard: CommandGuard::stale_ms(cfg.command_stale_ms, true),
            dt_ns: (cfg.dt * 1e9).round() as u64,
            goal: None,
            object_pos: cfg.object_pos,
            object_yaw: cfg.object_yaw,
            attached: None,
            tick: 0,
            backend_damping: true,
            cfg,
        }
    }

    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn q(&self) -> &[f64; NUM_JOINTS] {
        &self.q
    }

    pub fn root(&self) -> ([f64; 3], f64) {
        (self.root, self.yaw)
    }

    pub fn object(&self) -> ([f64; 3], f64, bool) {
        (self.object_pos, self.object_yaw, self.attached.is_some())
    }

    /// Whether the backend currently applies damping on its own (no or stale commands, or an override).
    pub fn backend_damping(&self) -> bool {
        self.backend_damping
    }

    /// Takes a new joint command (its age restarts at zero).
    pub fn apply_command(&mut self, cmd: &JointCommand) {
        self.cmd = *cmd;
        self.guard.on_command(
            self.tick * self.dt_ns,
            CommandCheck::of(cmd) == CommandCheck::Valid,
        );
    }

    /// Supervisor override: damping on the backend's own authority until cleared.
    pub fn set_override_damping(&mut self, on: bool) {
        self.guard.set_override(on);
    }

    pub fn set_goal(&mut self, goal: &Goal) {
        if goal.is_finite() && goal.goal_id != 0 {
            self.goal = Some(*goal);
        }
    }

    /// Places the object (e.g. a new trial).
    pub fn set_object(&mut self, pos: [f64; 3], yaw: f64) {
        self.object_pos = pos;
        self.object_yaw = yaw;
        self.attached = None;
    }

    /// Advances one step of `dt`.
    pub fn step(&mut self) {
        let dt = self.cfg.dt;
        self.tick += 1;
        self.backend_damping = self.guard.damp_cause(self.tick * self.dt_ns).is_some();
        for (i, joint) in JOINTS.iter().enumerate() {
            let (kp, kd, qd, dqd, ff) = if self.backend_damping {
                (0.0, self.cfg.backend_damping_kd, 0.0, 0.0, 0.0)
            } else {
                let c = &self.cmd;
                (
                    c.kp[i] as f64,
                    c.kd[i] as f64,
                    c.q[i] as f64,
                    c.dq[i] as f64,
                    c.tau_ff[i] as f64,
                )
            };
            let effort = joint.effort;
            let tau = (kp * (qd - self.q[i]) + kd * (dqd - self.dq[i]) + ff).clamp(-effort, effort);
            self.tau[i] = tau;
            // Semi-implicit Euler with the damping terms treated implicitly: stable for the stiff gains of the
            // deploy configurations at dt = 2 ms.
            let m = self.inertia[i];
            let b = self.cfg.joint_friction + if tau.abs() < effort { kd } else { 0.0 };
            let tau_explicit = tau
                + if tau.abs() < effort {
                    kd * self.dq[i]
                } else {
                    0.0
                };
            let dq_new = (m * self.dq[i] + dt * tau_explicit) / (m + dt * b);
            self.dq[i] = dq_new;
            self.q[i] += dt * dq_new;
            let (lo, hi) = (joint.lower, joint.upper);
            if self.q[i] < lo || self.q[i] > hi {
                // Hard stop at the mechanical limit.
                self.q[i] = self.q[i].clamp(lo, hi);
                self.dq[i] = 0.0;
            }
        }
        self.move_base(dt);
        self.update_object();
    }

    fn move_base(&mut self, dt: f64) {
        let mode = ControlMode::from_u32(self.cmd.mode);
        let driving = !self.backend_damping
            && matches!(mode, Some(ControlMode::HoldPose | ControlMode::Policy));
        let Some(goal) = self.goal.filter(|_| driving) else {
            self.root_vel_world = [0.0; 3];
            self.yaw_rate = 0.0;
            return;
        };
        let target = [
            goal.root_pos[0] as f64,
            goal.root_pos[1] as f64,
            goal.root_pos[2] as f64,
        ];
        let target_yaw = quat_yaw_of(&goal.root_quat);
        let dx = target[0] - self.root[0];
        let dy = target[1] - self.root[1];
        let d = (dx * dx + dy * dy).sqrt();
        let mut v = [0.0; 3];
        if d > 1e-4 {
            let s = (self.cfg.walk_speed * dt).min(d);
            v[0] = dx / d * s / dt;
            v[1] = dy / d * s / dt;
        }
        let dz = target[2] - self.root[2];
        // Locomotion goals keep the walking height; keyframes set the pelvis height (crouching).
        if goal.kind != goal_kind::LOCOMOTION || dz.abs() > 0.0 {
            v[2] = dz.clamp(-self.cfg.height_speed * dt, self.cfg.height_speed * dt) / dt;
        }
        let dyaw = wrap_pi(target_yaw - self.yaw);
        let yaw_step = dyaw.clamp(-self.cfg.turn_rate * dt, self.cfg.turn_rate * dt);
        for (k, vk) in v.iter().enumerate() {
            self.root[k] += vk * dt;
        }
        self.yaw = wrap_pi(self.yaw + yaw_step);
        self.root_vel_world = v;
        self.yaw_rate = yaw_step / dt;
    }

    /// Whether the active goal is reached (root within 2 cm and 3°, joints within 0.05 rad RMS).
    pub fn goal_reached(&self) -> bool {
        let Some(g) = self.goal else { return false };
        let dx = g.root_pos[0] as f64 - self.root[0];
        let dy = g.root_pos[1] as f64 - self.root[1];
        let dz = g.root_pos[2] as f64 - self.root[2];
        let pos_ok = (dx * dx + dy * dy + dz * dz).sqrt() < 0.02;
        let yaw_ok = wrap_pi(quat_yaw_of(&g.root_quat) - self.yaw).abs() < 3f64.to_radians();
        let mut se = 0.0;
        for i in 0..NUM_JOINTS {
            se += (g.q[i] as f64 - self.q[i]).powi(2);
        }
        pos_ok && yaw_ok && (se / NUM_JOINTS as f64).sqrt() < 0.05
    }

    fn update_object(&mut self) {
        if let Some(g) = self.goal {
            if self.goal_reached() {
                if g.has_object != 0 && self.attached.is_none() {
                    // Attach when the hands of the reached keyframe are at the object: the keyframe's object pose
                    // coincides with the observed object.
                    let kp = [
                        g.object_pos[0] as f64,
                        g.object_pos[1] as f64,
                        g.object_pos[2] as f64,
                    ];
                    let dist = ((kp[0] - self.object_pos[0]).powi(2)
                        + (kp[1] - self.object_pos[1]).powi(2)
                        + (kp[2] - self.object_pos[2]).powi(2))
                    .sqrt();
                    if dist < self.cfg.attach_distance {
                        let (c, s) = (self.yaw.cos(), self.yaw.sin());
                        let rx = self.object_pos[0] - self.root[0];
                        let ry = self.object_pos[1] - self.root[1];
                        let rel = [
                            c * rx + s * ry,
                            -s * rx + c * ry,
                            self.object_pos[2] - self.root[2],
                        ];
                        self.attached = Some((rel, wrap_pi(self.object_yaw - self.yaw)));
                    }
                } else if g.has_object == 0 && self.attached.is_some() {
                    // Released: the object stays where the hands put it, resting on the floor below.
                    self.attached = None;
                    self.object_pos[2] = self.cfg.object_half_extents[2];
                }
            }
        }
        if let (Some(_), Some(g)) = (self.attached, self.goal.filter(|g| g.has_object != 0)) {
            // Held by a keyframe that holds it: the hands carry it where that keyframe puts it relative to the
            // root (the retargeted keyframe's palms are on the object's sides), so lifting and lowering move it.
            let gyaw = quat_yaw_of(&g.root_quat);
            let rx = g.object_pos[0] as f64 - g.root_pos[0] as f64;
            let ry = g.object_pos[1] as f64 - g.root_pos[1] as f64;
            let (cg, sg) = (gyaw.cos(), gyaw.sin());
            let rel = [
                cg * rx + sg * ry,
                -sg * rx + cg * ry,
                g.object_pos[2] as f64 - g.root_pos[2] as f64,
            ];
            let dyaw = wrap_pi(quat_yaw_of(&g.object_quat) - gyaw);
            self.attached = Some((rel, dyaw));
        }
        if let Some((rel, dyaw)) = self.attached {
            let (c, s) = (self.yaw.cos(), self.yaw.sin());
            self.object_pos = [
                self.root[0] + c * rel[0] - s * rel[1],
                self.root[1] + s * rel[0] + c * rel[1],
                self.root[2] + rel[2],
            ];
            self.object_yaw = wrap_pi(self.yaw + dyaw);
        }
    }

    /// Writes the robot state (header left to the publisher).
    pub fn write_state(&self, s: &mut RobotState, lockstep: bool) {
        s.tick = self.tick;
        s.applied_command_seq = self.cmd.header.seq;
        for i in 0..NUM_JOINTS {
            s.q[i] = self.q[i] as f32;
            s.dq[i] = self.dq[i] as f32;
            s.tau[i] = self.tau[i] as f32;
        }
        let (c, sn) = (self.yaw.cos(), self.yaw.sin());
        let v = self.root_vel_world;
        s.base_lin_vel = [
            (c * v[0] + sn * v[1]) as f32,
            (-sn * v[0] + c * v[1]) as f32,
            v[2] as f32,
        ];
        s.base_ang_vel = [0.0, 0.0, self.yaw_rate as f32];
        s.imu_quat = yaw_quat_f32(self.yaw);
        s.root_quat = s.imu_quat;
        s.projected_gravity = [0.0, 0.0, -1.0];
        s.accel = [0.0, 0.0, 9.81];
        s.root_pos = [
            self.root[0] as f32,
            self.root[1] as f32,
            self.root[2] as f32,
        ];
        s.foot_contact = [1, 1];
        s.flags = state_flags::GROUND_TRUTH
            | if lockstep { state_flags::LOCKSTEP } else { 0 }
            | if self.backend_damping {
                state_flags::BACKEND_DAMPING
            } else {
                0
            };
    }

    pub fn write_object(&self, o: &mut ObjectState) {
        o.pos = [
            self.object_pos[0] as f32,
            self.object_pos[1] as f32,
            self.object_pos[2] as f32,
        ];
        o.quat = yaw_quat_f32(self.object_yaw);
        let h = self.cfg.object_half_extents;
        o.half_extents = [h[0] as f32, h[1] as f32, h[2] as f32];
        o.object_id = 1;
        o.valid = 1;
        o.attached = self.attached.is_some() as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold(q: [f32; NUM_JOINTS]) -> JointCommand {
        let mut c = JointCommand {
            q,
            mode: ControlMode::HoldPose as u32,
            ..Default::default()
        };
        for (i, j) in JOINTS.iter().enumerate() {
            c.kp[i] = j.hold_kp as f32;
            c.kd[i] = j.hold_kd as f32;
        }
        c
    }

    #[test]
    fn pd_commands_drive_each_joint_to_its_target_without_overshooting_the_limits() {
        let mut p = KinematicPlant::new(PlantConfig::default());
        let mut target = [0.0f32; NUM_JOINTS];
        target[3] = 1.2; // left knee
        target[18] = 1.0; // left elbow
        let cmd = hold(target);
        for _ in 0..1500 {
            p.apply_command(&cmd);
            p.step();
        }
        for i in 0..NUM_JOINTS {
            // Gravity-free PD: converges to the target.
            assert!(
                (p.q()[i] - target[i] as f64).abs() < 2e-3,
                "joint {i}: {}",
                p.q()[i]
            );
        }
    }

    #[test]
    fn without_commands_the_plant_damps_on_its_own() {
        let mut p = KinematicPlant::new(PlantConfig::default());
        p.step();
        assert!(p.backend_damping());
        let cmd = hold([0.0; NUM_JOINTS]);
        p.apply_command(&cmd);
        p.step();
        assert!(!p.backend_damping());
        for _ in 0..30 {
            p.step(); // 60 ms without a new command: older than the 50 ms limit
        }
        assert!(p.backend_damping());
    }

    #[test]
    fn torques_are_clamped_to_the_effort_limits() {
        let mut p = KinematicPlant::new(PlantConfig::default());
        let mut cmd = hold(kino_robot::default_pose().map(|v| v as f32));
        cmd.q[20] = 1.5; // wrist pitch, effort 5 N·m
        cmd.kp[20] = 500.0;
        p.apply_command(&cmd);
        p.step();
        let mut s = RobotState::default();
        p.write_state(&mut s, false);
        assert!((s.tau[20] - 5.0).abs() < 1e-4, "{}", s.tau[20]);
    }

    #[test]
    fn the_base_walks_to_the_goal_root_at_walking_speed() {
        let mut p = KinematicPlant::new(PlantConfig::default());
        let q = kino_robot::default_pose().map(|v| v as f32);
        let goal = Goal {
            goal_id: 1,
            root_pos: [1.2, 0.0, 0.76],
            root_quat: yaw_quat_f32(0.0),
            q,
            kind: goal_kind::LOCOMOTION,
            ..Default::default()
        };
        p.set_goal(&goal);
        let cmd = hold(q);
        for _ in 0..500 {
            p.apply_command(&cmd);
            p.step();
        }
        // 1 s at 0.6 m/s
        assert!((p.root().0[0] - 0.6).abs() < 0.01, "{:?}", p.root());
        for _ in 0..1000 {
            p.apply_command(&cmd);
            p.step();
        }
        assert!((p.root().0[0] - 1.2).abs() < 1e-3);
        assert!(p.goal_reached());
    }

    #[test]
    fn a_reached_holding_keyframe_attaches_the_object_and_a_release_keyframe_drops_it() {
        let cfg = PlantConfig {
            object_pos: [0.5, 0.0, 0.15],
            ..Default::default()
        };
        let mut p = KinematicPlant::new(cfg);
        let q = kino_robot::default_pose().map(|v| v as f32);
        let mut pick = Goal {
            goal_id: 1,
            root_pos: [0.0, 0.0, 0.76],
            root_quat: yaw_quat_f32(0.0),
            q,
            has_object: 1,
            object_pos: [0.5, 0.0, 0.15],
            object_quat: yaw_quat_f32(0.0),
            ..Default::default()
        };
        p.set_goal(&pick);
        let cmd = hold(q);
        for _ in 0..10 {
            p.apply_command(&cmd);
            p.step();
        }
        assert!(p.object().2, "attached");
        // A carry keyframe holds the object where its hands are: 0.5 m ahead of its root.
        pick.goal_id = 2;
        pick.root_pos = [1.0, 0.0, 0.76];
        pick.object_pos = [1.5, 0.0, 0.45];
        p.set_goal(&pick);
        for _ in 0..1500 {
            p.apply_command(&cmd);
            p.step();
        }
        assert!(
            (p.object().0[0] - 1.5).abs() < 1e-3,
            "carried: {:?}",
            p.object()
        );
        let mut release = pick;
        release.goal_id = 3;
        release.has_object = 0;
        p.set_goal(&release);
        for _ in 0..10 {
            p.apply_command(&cmd);
            p.step();
        }
        assert!(!p.object().2, "released");
        assert!((p.object().0[0] - 1.5).abs() < 1e-3);
    }

    #[test]
    fn invalid_commands_are_classified_and_never_applied() {
        let q = kino_robot::default_pose().map(|v| v as f32);
        let mut c = hold(q);
        assert_eq!(CommandCheck::of(&c), CommandCheck::Valid);
        c.q[0] = 10.0;
        assert_eq!(CommandCheck::of(&c), CommandCheck::TargetOutsideLimits);
        c.q[0] = f32::NAN;
        assert_eq!(CommandCheck::of(&c), CommandCheck::NonFinite);
        let mut p = KinematicPlant::new(PlantConfig::default());
        p.apply_command(&c);
        p.step();
        assert!(p.backend_damping());
    }
}
