//! The whole-body keyframe controller ([`kino_wbc`]) in the controller slot, alone or beside a locomotion policy.
//!
//! [`WbcAdapter`] turns the bus messages (robot state, goal, object state) into the controller's inputs and its
//! targets, gains and feed-forward torques into the joint command. [`ManipulationSwitch`] runs a locomotion
//! policy for the path planner's goals and the whole-body controller for keyframe goals, as GR00T's decoupled
//! whole-body control and Unitree's arm-SDK split do: it hands over only when the robot stands still on both feet,
//! starting the whole-body reference from the measured pose and fading the previous targets into it (no jump in
//! the commanded targets); while the policy walks with the object held, the arms keep the whole-body
//! controller's last grasp targets and squeeze. Allocation-free per tick.

use glam::DVec3;
use ipc_schemas::geom::quat_yaw_f32;
use ipc_schemas::{goal_kind, Goal, JointCommand, ObjectState, NUM_JOINTS};
use kino_wbc::controller::{WbcGoal, WbcObject};
use kino_wbc::{KeyframeController, Stage, WbcInput};

use crate::core::{Controller, ControllerFault, StartPose, TickInput};

/// First SDK index of the arms (left shoulder pitch); the arms are 15..29.
const ARMS: usize = 15;
/// First SDK index of the waist (yaw, roll, pitch: 12..15).
const WAIST: usize = 12;
/// Horizontal base speed under which the robot counts as standing still, m/s, and for how long, ticks.
const STILL_SPEED: f32 = 0.05;
const STILL_TICKS: u32 = 250;
const CARRY_STILL_SPEED: f32 = 0.15;
const CARRY_STILL_TICKS: u32 = 40;
/// Braking while carrying: the pursuit target lies this many seconds of motion behind the held pose (gain 1: the
/// command is the position error − 0.5 × the velocity).
const BRAKE_S: f32 = 0.5;
/// Walking with the object toward a path goal: the pursuit target is pulled back by this many seconds of motion
/// (command = error − 1.0 × velocity), so the loaded robot, slow to stop, begins braking 0.3 m before the goal at
/// its 0.3 m/s carrying pace (with 0.5 s it stopped 0.15 m past the goal).
const CARRY_DAMPING_S: f32 = 1.0;
/// Hand-over from the whole-body controller to the walking policy: the command fades from the whole-body
/// controller's last one into the policy's over this many ticks (1 s at 500 Hz), so the legs rise from the lift's
/// stance to the policy's instead of jumping.
const BLEND_TICKS: u32 = 500;
/// An object reported with neither hand on it for this long, while the whole-body controller holds it, has left
/// the hands, s. Longer than a hand's contact flickers while carrying (MuJoCo: one hand at a time, for tens of ms;
/// the perceived hold: one 50 Hz sample), shorter than the executive's wait before it judges a stage.
pub const GRASP_LOST_S: f64 = 0.5;

/// Walking-speed scale while the object is held (0.5 m/s → 0.2 m/s): a carry is slow.
const CARRY_SPEED_SCALE: f32 = 0.4;

pub struct WbcAdapter {
    wbc: KeyframeController,
    dt: f64,
    qpos: [f64; 36],
    dq: [f64; NUM_JOINTS],
    goal: WbcGoal,
    object: WbcObject,
}

impl WbcAdapter {
    pub fn new(wbc: KeyframeController, rate_hz: f64) -> Self {
        Self {
            wbc,
            dt: 1.0 / rate_hz,
            qpos: [0.0; 36],
            dq: [0.0; NUM_JOINTS],
            goal: WbcGoal {
                id: 0,
                root_pos: DVec3::ZERO,
                q: [0.0; NUM_JOINTS],
                object_pos: DVec3::ZERO,
                has_object: false,
                duration_s: 0.0,
            },
            object: WbcObject {
                pos: DVec3::ZERO,
                quat: [1.0, 0.0, 0.0, 0.0],
                half_extents: DVec3::ZERO,
            },
        }
    }

    pub fn controller(&self) -> &KeyframeController {
        &self.wbc
    }

    fn read_state(&mut self, input: &TickInput) {
        let s = input.state;
        for k in 0..3 {
            self.qpos[k] = f64::from(s.root_pos[k]);
        }
        for k in 0..4 {
            self.qpos[3 + k] = f64::from(s.root_quat[k]);
        }
        for j in 0..NUM_JOINTS {
            self.qpos[7 + j] = f64::from(s.q[j]);
            self.dq[j] = f64::from(s.dq[j]);
        }
    }

    /// Enters from another controller whose last targets were `last` (faded into the reference).
    /// Enters from another controller whose last command was `last` (its targets and gains set the first command).
    pub fn enter_from(&mut self, input: &TickInput, last: Option<&JointCommand>) {
        self.read_state(input);
        let (mut t, mut kp) = ([0.0f64; NUM_JOINTS], [0.0f64; NUM_JOINTS]);
        if let Some(l) = last {
            for j in 0..NUM_JOINTS {
                t[j] = f64::from(l.q[j]);
                kp[j] = f64::from(l.kp[j]);
            }
        }
        self.wbc.enter(&self.qpos, last.map(|_| (&t, &kp)));
    }

    /// The current stage's trajectory has ended.
    pub fn stage_done(&self) -> bool {
        let st = self.wbc.status();
        st.stage == Stage::Hold || st.progress >= 1.0
    }

    pub fn holding(&self) -> bool {
        self.wbc.status().holding
    }
}

impl Controller for WbcAdapter {
    fn name(&self) -> &'static str {
        "wbc"
    }

    fn enter(&mut self, input: &TickInput) {
        self.enter_from(input, None);
    }

    fn tick(&mut self, input: &TickInput, cmd: &mut JointCommand) -> Result<(), ControllerFault> {
        self.read_state(input);
        let goal_in = input.goal.filter(|g| g.kind == goal_kind::KEYFRAME);
        if let Some(g) = goal_in {
            self.goal = WbcGoal {
                id: g.goal_id,
                root_pos: DVec3::new(
                    f64::from(g.root_pos[0]),
                    f64::from(g.root_pos[1]),
                    f64::from(g.root_pos[2]),
                ),
                q: {
                    let mut q = [0.0; NUM_JOINTS];
                    for (o, x) in q.iter_mut().zip(g.q.iter()) {
                        *o = f64::from(*x);
                    }
                    q
                },
                object_pos: DVec3::new(
                    f64::from(g.object_pos[0]),
                    f64::from(g.object_pos[1]),
                    f64::from(g.object_pos[2]),
                ),
                has_object: g.has_object != 0,
                duration_s: f64::from(g.duration_s),
            };
        }
        let object_in = input.object.filter(|o| o.valid != 0);
        if let Some(o) = object_in {
            self.object = WbcObject {
                pos: DVec3::new(
                    f64::from(o.pos[0]),
                    f64::from(o.pos[1]),
                    f64::from(o.pos[2]),
                ),
                quat: [
                    f64::from(o.quat[0]),
                    f64::from(o.quat[1]),
                    f64::from(o.quat[2]),
                    f64::from(o.quat[3]),
                ],
                half_extents: DVec3::new(
                    f64::from(o.half_extents[0]),
                    f64::from(o.half_extents[1]),
                    f64::from(o.half_extents[2]),
                ),
            };
        }
        let out = self.wbc.tick(&WbcInput {
            qpos: &self.qpos,
            dq: &self.dq,
            goal: goal_in.map(|_| &self.goal),
            object: object_in.map(|_| &self.object),
            dt: self.dt,
        });
        if !out.write_into(cmd) {
            return Err(ControllerFault {
                reason: "whole-body controller output is not finite",
            });
        }
        Ok(())
    }
}

/// Notices a grasp the object has left: the whole-body controller's hold is its own record (made at the end of a
/// pick, ended by a release), and a box that slipped out during a lift lay at the feet while the controller still
/// held it, so the next pick was planned as a lift of nothing (`kino eval --perception`, trial 0 of seed 1). The
/// grasp counts as lost once the object state has reported neither hand on the object for [`GRASP_LOST_S`] while
/// the controller holds it; not while it lets go (a release ends the hold itself), and not without an object
/// state (no evidence either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GraspWatch {
    untouched_ticks: u32,
    limit_ticks: u32,
    /// Grasps given up so far.
    pub lost: u32,
}

impl GraspWatch {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            untouched_ticks: 0,
            limit_ticks: (GRASP_LOST_S * rate_hz).ceil().max(1.0) as u32,
            lost: 0,
        }
    }

    /// One tick: whether the controller holds the object and is letting it go, and the object state. True on the
    /// tick the grasp counts as lost.
    pub fn lost(&mut self, holding: bool, releasing: bool, object: Option<&ObjectState>) -> bool {
        let untouched = object.is_some_and(|o| {
            o.valid != 0 && o.contacts & ipc_schemas::object_contact::BOTH_HANDS == 0
        });
        if !(holding && !releasing && untouched) {
            self.untouched_ticks = 0;
            return false;
        }
        self.untouched_ticks = self.untouched_ticks.saturating_add(1);
        if self.untouched_ticks < self.limit_ticks {
            return false;
        }
        self.untouched_ticks = 0;
        self.lost = self.lost.saturating_add(1);
        true
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Active {
    Locomotion,
    WholeBody,
}

/// A locomotion policy for path goals, the whole-body controller for keyframe goals.
pub struct ManipulationSwitch {
    loco: Box<dyn Controller>,
    wbc: WbcAdapter,
    active: Active,
    speed_lp: f32,
    still_ticks: u32,
    alpha: f32,
    /// The last command sent (its targets and gains hand over to the whole-body controller).
    last_cmd: JointCommand,
    /// The arms' grasp command (targets, gains, feed-forward) kept while walking with the object.
    arm_cmd: JointCommand,
    /// The whole-body controller's last command at the hand-over to the policy, and the ticks since.
    from_cmd: JointCommand,
    blend_tick: u32,
    /// The braking target while carrying towards a keyframe goal (rewritten every tick).
    brake_goal: Goal,
    /// Where the robot stood (x, y) and how it faced when a keyframe goal found it walking with the object: the
    /// braking holds that pose.
    hold_pos: [f32; 2],
    hold_quat: [f32; 4],
    switches: u64,
    /// The last tick's goal was a keyframe (the whole-body controller's, taken over or pending).
    keyframe_goal: bool,
    grasp_watch: GraspWatch,
}

impl ManipulationSwitch {
    pub fn new(loco: Box<dyn Controller>, wbc: WbcAdapter, rate_hz: f64) -> Self {
        Self {
            loco,
            wbc,
            active: Active::Locomotion,
            speed_lp: 0.0,
            still_ticks: 0,
            // Base speed low-passed with τ = 0.5 s: a step's sway must not count as standing still.
            alpha: (1.0 / (0.5 * rate_hz)) as f32,
            last_cmd: JointCommand::default(),
            arm_cmd: JointCommand::default(),
            from_cmd: JointCommand::default(),
            blend_tick: BLEND_TICKS,
            brake_goal: Goal::default(),
            hold_pos: [0.0; 2],
            hold_quat: [1.0, 0.0, 0.0, 0.0],
            switches: 0,
            keyframe_goal: false,
            grasp_watch: GraspWatch::new(rate_hz),
        }
    }

    fn still(&mut self, input: &TickInput) -> bool {
        let v = input.state.base_lin_vel;
        let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
        self.speed_lp += self.alpha * (speed - self.speed_lp);
        let both_feet = input.state.foot_contact == [1, 1];
        // Carrying, the walking policy does not come to rest at zero command (the load makes it step on):
        // the whole-body controller takes over in the next double support at walking-pace speed.
        let (speed, ticks) = if self.wbc.holding() {
            (CARRY_STILL_SPEED, CARRY_STILL_TICKS)
        } else {
            (STILL_SPEED, STILL_TICKS)
        };
        if self.speed_lp < speed && both_feet {
            self.still_ticks = self.still_ticks.saturating_add(1);
        } else {
            self.still_ticks = 0;
        }
        self.still_ticks >= ticks
    }
}

impl Controller for ManipulationSwitch {
    fn name(&self) -> &'static str {
        match self.active {
            Active::Locomotion => self.loco.name(),
            Active::WholeBody => "wbc",
        }
    }

    fn enter(&mut self, input: &TickInput) {
        self.active = Active::Locomotion;
        self.loco.enter(input);
        self.still_ticks = 0;
        self.speed_lp = 0.0;
    }

    fn tick(&mut self, input: &TickInput, cmd: &mut JointCommand) -> Result<(), ControllerFault> {
        let st = self.wbc.wbc.status();
        if self
            .grasp_watch
            .lost(st.holding, st.stage == Stage::Release, input.object)
        {
            self.wbc.wbc.lose_grasp();
        }
        let still = self.still(input);
        let keyframe = input.goal.is_some_and(|g| g.kind == goal_kind::KEYFRAME);
        let path = input.goal.is_some_and(|g| g.kind == goal_kind::LOCOMOTION);
        if keyframe && !self.keyframe_goal {
            let s = input.state;
            self.hold_pos = [s.root_pos[0], s.root_pos[1]];
            self.hold_quat = s.root_quat;
        }
        self.keyframe_goal = keyframe;
        match self.active {
            Active::Locomotion if keyframe && still => {
                self.wbc.enter_from(input, Some(&self.last_cmd));
                self.active = Active::WholeBody;
                self.switches += 1;
            }
            Active::WholeBody if path && self.wbc.stage_done() => {
                self.arm_cmd = self.last_cmd;
                self.from_cmd = self.last_cmd;
                self.blend_tick = 0;
                self.loco.enter(input);
                self.active = Active::Locomotion;
                self.switches += 1;
            }
            _ => {}
        }
        match self.active {
            Active::Locomotion => {
                // A keyframe goal is no walking target: the policy stands (zero command) until the hand-over. A
                // pursuit command toward it never drops under the gait's stand threshold (holosoma: 0.01 m/s,
                // i.e. 1 cm of error at gain 1), so the feet would keep stepping and the hand-over never come.
                let holding = self.wbc.holding();
                let walk = match (keyframe, holding, input.goal) {
                    // Carrying, zero command does not stop the walking policy (the load makes it step on): it
                    // holds the pose where the keyframe goal found it, with a command against its velocity
                    // (position and damping), until the next double support hands over. A target behind the
                    // moving base alone (damping without position) let the loaded robot step on 0.28 m past the
                    // carry's goal at 0.1–0.25 m/s for 1.6 s; the whole-body controller then took over in motion
                    // and the robot fell in the lowering (kino demo, 1 run of 6 with two demos at once).
                    //
                    // Walking with it toward a path goal, the same velocity term damps the pursuit (command =
                    // error − 0.5 × velocity): position control with damping, so the loaded robot stops at the goal
                    // instead of running past it.
                    (_, true, Some(g)) => {
                        let s = input.state;
                        let yaw = quat_yaw_f32(&s.root_quat);
                        let (sn, cs) = yaw.sin_cos();
                        let v = s.base_lin_vel;
                        let vw = [cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]];
                        self.brake_goal = *g;
                        let (to, k) = if keyframe {
                            self.brake_goal.root_quat = self.hold_quat;
                            (self.hold_pos, BRAKE_S)
                        } else {
                            ([g.root_pos[0], g.root_pos[1]], CARRY_DAMPING_S)
                        };
                        self.brake_goal.root_pos[0] = to[0] - k * vw[0];
                        self.brake_goal.root_pos[1] = to[1] - k * vw[1];
                        TickInput {
                            goal: Some(&self.brake_goal),
                            ..*input
                        }
                    }
                    (true, _, _) => TickInput {
                        goal: None,
                        ..*input
                    },
                    _ => *input,
                };
                self.loco.set_carrying(holding, CARRY_SPEED_SCALE);
                // While the legs rise into the policy's stance the policy stands (no walking target yet).
                let walk = if self.blend_tick < BLEND_TICKS {
                    TickInput { goal: None, ..walk }
                } else {
                    walk
                };
                self.loco.tick(&walk, cmd)?;
                if self.blend_tick < BLEND_TICKS {
                    self.blend_tick += 1;
                    let s = self.blend_tick as f32 / BLEND_TICKS as f32;
                    let f = &self.from_cmd;
                    for j in 0..ARMS {
                        cmd.q[j] = f.q[j] + s * (cmd.q[j] - f.q[j]);
                        cmd.kp[j] = f.kp[j] + s * (cmd.kp[j] - f.kp[j]);
                        cmd.kd[j] = f.kd[j] + s * (cmd.kd[j] - f.kd[j]);
                        cmd.tau_ff[j] = f.tau_ff[j] + s * (cmd.tau_ff[j] - f.tau_ff[j]);
                        cmd.dq[j] *= s;
                    }
                }
                // Carrying, the whole-body controller keeps the arms (grasp targets and squeeze) and the waist (the
                // lift's lean back against the load): with the waist given back to the policy the load tipped the
                // robot forward and it ran at 0.6–0.9 m/s for a 0.2 m/s command until it fell.
                if holding {
                    let a = &self.arm_cmd;
                    cmd.q[WAIST..].copy_from_slice(&a.q[WAIST..]);
                    cmd.kp[WAIST..].copy_from_slice(&a.kp[WAIST..]);
                    cmd.kd[WAIST..].copy_from_slice(&a.kd[WAIST..]);
                    cmd.dq[WAIST..].fill(0.0);
                    cmd.tau_ff[WAIST..].copy_from_slice(&a.tau_ff[WAIST..]);
                }
            }
            Active::WholeBody => {
                self.wbc.tick(input, cmd)?;
                self.arm_cmd = *cmd;
            }
        }
        self.last_cmd = *cmd;
        Ok(())
    }

    fn start_pose(&self) -> Option<StartPose> {
        self.loco.start_pose()
    }

    fn tracks_goal_joints(&self) -> bool {
        self.active == Active::WholeBody
    }

    /// A keyframe goal is in progress until the whole-body controller has taken over and its stage trajectory
    /// has ended; the legs rising into the walking policy's stance after a hand-over count too.
    fn goal_in_progress(&self) -> bool {
        match self.active {
            Active::Locomotion => self.keyframe_goal || self.blend_tick < BLEND_TICKS,
            Active::WholeBody => self.keyframe_goal && !self.wbc.stage_done(),
        }
    }

    fn grasps_lost(&self) -> u32 {
        self.grasp_watch.lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_schemas::object_contact::{ENVIRONMENT, LEFT_HAND, RIGHT_HAND};

    fn object(contacts: u8) -> ObjectState {
        ObjectState {
            valid: 1,
            contacts,
            ..Default::default()
        }
    }

    #[test]
    fn a_held_object_reported_with_no_hand_on_it_for_half_a_second_is_a_lost_grasp() {
        let mut w = GraspWatch::new(500.0);
        let dropped = object(ENVIRONMENT);
        let lost_at = (1..=1000).find(|_| w.lost(true, false, Some(&dropped)));
        assert_eq!(lost_at, Some(250));
        assert_eq!(w.lost, 1);
    }

    #[test]
    fn a_flickering_hand_contact_or_one_hand_on_the_object_keeps_the_grasp() {
        let mut w = GraspWatch::new(500.0);
        for tick in 0..5000 {
            // One hand at a time flickers off for 20 ms of every 100 ms; both are off for 0.2 s once a second.
            let c = match tick % 500 {
                0..=99 => 0,
                t if t % 50 < 10 => RIGHT_HAND,
                _ => LEFT_HAND | RIGHT_HAND,
            };
            assert!(!w.lost(true, false, Some(&object(c))), "tick {tick}");
        }
        assert_eq!(w.lost, 0);
    }

    #[test]
    fn no_grasp_is_lost_while_releasing_not_holding_or_without_an_object_state() {
        let mut w = GraspWatch::new(500.0);
        let gone = object(0);
        let invalid = ObjectState::default();
        for _ in 0..2000 {
            assert!(!w.lost(true, true, Some(&gone)));
            assert!(!w.lost(false, false, Some(&gone)));
            assert!(!w.lost(true, false, None));
            assert!(!w.lost(true, false, Some(&invalid)));
        }
        assert_eq!(w.lost, 0);
    }
}
