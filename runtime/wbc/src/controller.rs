//! The keyframe controller: a keyframe goal becomes a stage (reach and squeeze, move the held object, release,
//! posture); each stage is a min-jerk trajectory of task targets from the targets (and weights) the previous stage
//! ended with — or, after an entry, from where the reference is; every tick one IK step moves the reference, and
//! the joints track it by PD with feed-forward torques.

use glam::{DMat3, DVec3};
use kino_robot::{Model, JOINTS, NUM_JOINTS};

use crate::grasp::{GraspFrame, GraspGeometry};
use crate::ik::{TaskIk, TaskTargets, Weights};
use crate::model::{WholeBody, NQ};
use crate::WbcError;

/// Tunables, with the values measured to work in MuJoCo with the 29-DoF G1.
#[derive(Debug, Clone, Copy)]
pub struct WbcConfig {
    /// PD gains per joint group: legs (hips, knees), ankles, waist, shoulders and elbows, wrists.
    pub kp: [f64; NUM_JOINTS],
    pub kd: [f64; NUM_JOINTS],
    pub weights: Weights,
    pub grasp: GraspGeometry,
    /// The payload the feed-forward assumes once the object is held, kg (the task's box: 2 kg).
    pub object_mass_kg: f64,
    /// Feed-forward squeeze per hand, N (with μ = 1 two hands at 40 N hold 8 kg; the wrists' 5 N·m limit the
    /// force a hand can press with at its 0.1 m lever).
    pub squeeze_n: f64,
    /// Centre of mass target ahead of the middle of the feet, m.
    pub com_ahead_m: f64,
    /// Balance correction: the reference's centre of mass moves against the measured error, gain and limit.
    pub balance_gain: f64,
    /// Ankle strategy: ankle pitch torque per metre of centre-of-mass error ahead of its target and per m/s of
    /// its velocity, both ankles together (positive pitch torque pushes the body back over the feet).
    pub ankle_kp: f64,
    pub ankle_kd: f64,
    /// The same sideways: ankle roll torque per metre of centre-of-mass error to the left of its target and per
    /// m/s, both ankles together (negative roll torque pushes the body right), each ankle's share bounded by
    /// `ankle_roll_max_nm` (a foot tips onto its edge beyond its half-width times its load).
    pub ankle_roll_kp: f64,
    pub ankle_roll_kd: f64,
    pub ankle_roll_max_nm: f64,
    pub balance_limit_m: f64,
    /// Lowest pelvis height the IK may choose, m.
    pub pelvis_min_z: f64,
    /// The knees stay this far behind the object's near face, m.
    pub knee_clearance_m: f64,
    /// Highest lift of the object's centre above where it was grasped, m.
    pub max_lift_m: f64,
    /// A lifted object's centre ends this far ahead of the middle of the feet, along the approach, m (close to the
    /// body: less moment for the walking policy to balance; the 0.48–0.52 m picks put it at 0.40–0.44 m).
    pub carry_ahead_m: f64,
    /// Pelvis height, its task weight and torso pitch at the end of a lift: standing nearly straight, leaning
    /// back a little against the load, so that the walking policy takes over from a pose close to its own.
    pub lift_pelvis_z: f64,
    pub lift_pelvis_weight: f64,
    pub lift_torso_pitch: f64,
    /// Lowering a held object: the first part (this fraction of the stage) bends at the hips to a pelvis height
    /// and torso pitch, ending with the object's centre this far above where it is put down; the rest squats.
    pub place_hinge_above_m: f64,
    pub place_hinge_pelvis_z: f64,
    pub place_hinge_torso_pitch: f64,
    pub place_hinge_fraction: f64,
    /// Distance of a palm from its squeeze target within which a grasp counts as made, m.
    pub grasp_tolerance_m: f64,
    /// Transition from the previous controller's targets, s.
    pub blend_s: f64,
}

impl Default for WbcConfig {
    fn default() -> Self {
        let mut kp = [0.0; NUM_JOINTS];
        let mut kd = [0.0; NUM_JOINTS];
        for (i, j) in JOINTS.iter().enumerate() {
            let n = j.name;
            let (p, d) = if n.contains("ankle") {
                (150.0, 4.0)
            } else if n.contains("hip") || n.contains("knee") || n.contains("waist") {
                (250.0, 6.0)
            } else if n.contains("wrist") {
                (20.0, 1.0)
            } else {
                (80.0, 2.5)
            };
            kp[i] = p;
            kd[i] = d;
        }
        Self {
            kp,
            kd,
            weights: Weights::default(),
            grasp: GraspGeometry::default(),
            object_mass_kg: 2.0,
            squeeze_n: 40.0,
            com_ahead_m: 0.03,
            balance_gain: 0.5,
            // Measured in MuJoCo (box 0.48–0.52 m ahead): without it the crouched robot, a compliant inverted
            // pendulum under joint PD, falls backwards once its centre of mass drifts 5 cm; 700/100 holds at
            // 0.50–0.52 m only, 1500/300 over the whole range.
            ankle_kp: 1500.0,
            ankle_kd: 300.0,
            // The G1's foot is ~0.1 m wide: under half the robot's weight (~170 N) it tips at ~8 N·m about its
            // edge. The crouched robot drifted 4–10 cm sideways with an ankle roll at its limit before falls in
            // the squat and the stand-up (`kino eval` layouts, from the recordings).
            ankle_roll_kp: 300.0,
            ankle_roll_kd: 60.0,
            ankle_roll_max_nm: 6.0,
            balance_limit_m: 0.04,
            pelvis_min_z: 0.40,
            knee_clearance_m: 0.07,
            max_lift_m: 0.45,
            lift_pelvis_z: 0.74,
            lift_pelvis_weight: 20.0,
            lift_torso_pitch: -0.1,
            carry_ahead_m: 0.42,
            place_hinge_above_m: 0.14,
            place_hinge_pelvis_z: 0.68,
            place_hinge_torso_pitch: 0.75,
            place_hinge_fraction: 0.6,
            grasp_tolerance_m: 0.16,
            blend_s: 0.5,
        }
    }
}

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Stage {
    /// No goal yet: hold the pose it was entered in.
    Hold = 0,
    /// Hands around the object, then pressing its faces.
    Pick = 1,
    /// Moving the held object (lift, place).
    MoveObject = 2,
    /// Letting go: hands outward, then back.
    Release = 3,
    /// Whole-body posture without an object.
    Posture = 4,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Hold => "hold",
            Stage::Pick => "pick",
            Stage::MoveObject => "move_object",
            Stage::Release => "release",
            Stage::Posture => "posture",
        }
    }
}

/// A keyframe goal in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WbcGoal {
    pub id: u64,
    pub root_pos: DVec3,
    pub q: [f64; NUM_JOINTS],
    pub object_pos: DVec3,
    pub has_object: bool,
    pub duration_s: f64,
}

/// The observed object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WbcObject {
    pub pos: DVec3,
    pub quat: [f64; 4],
    pub half_extents: DVec3,
}

/// One tick's inputs: the measured configuration (root pose and joints) and joint rates, the goal, the object.
pub struct WbcInput<'a> {
    pub qpos: &'a [f64; NQ],
    pub dq: &'a [f64; NUM_JOINTS],
    pub goal: Option<&'a WbcGoal>,
    pub object: Option<&'a WbcObject>,
    /// Loop period, s.
    pub dt: f64,
}

/// Joint targets, gains and feed-forward torques, SDK order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WbcCommand {
    pub q: [f64; NUM_JOINTS],
    pub dq: [f64; NUM_JOINTS],
    pub kp: [f64; NUM_JOINTS],
    pub kd: [f64; NUM_JOINTS],
    pub tau: [f64; NUM_JOINTS],
}

impl Default for WbcCommand {
    fn default() -> Self {
        Self {
            q: [0.0; NUM_JOINTS],
            dq: [0.0; NUM_JOINTS],
            kp: [0.0; NUM_JOINTS],
            kd: [0.0; NUM_JOINTS],
            tau: [0.0; NUM_JOINTS],
        }
    }
}

impl WbcCommand {
    /// Writes targets, gains and feed-forward into a bus joint command (f32, SDK order); false when any value is
    /// not finite (nothing is written then).
    pub fn write_into(&self, cmd: &mut ipc_schemas::JointCommand) -> bool {
        let all = [&self.q, &self.dq, &self.kp, &self.kd, &self.tau];
        if !all.iter().all(|a| a.iter().all(|v| v.is_finite())) {
            return false;
        }
        let out = [
            &mut cmd.q,
            &mut cmd.dq,
            &mut cmd.kp,
            &mut cmd.kd,
            &mut cmd.tau_ff,
        ];
        for (src, dst) in all.into_iter().zip(out) {
            for (d, s) in dst.iter_mut().zip(src.iter()) {
                *d = *s as f32;
            }
        }
        true
    }
}

/// What the controller reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WbcStatus {
    pub stage: Stage,
    /// 0..1 through the current stage's trajectory.
    pub progress: f64,
    /// The hands hold the object (grasp made and not yet released).
    pub holding: bool,
    /// Largest distance of a palm from its target, m (hand stages).
    pub hand_err_m: f64,
    /// Measured centre of mass minus its target, horizontal norm, m.
    pub com_err_m: f64,
    /// Goal id the stage belongs to.
    pub goal_id: u64,
}

/// Task values that are interpolated between stage start and end.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Waypoint {
    com_xy: [f64; 2],
    pelvis_z: f64,
    torso_pitch: f64,
    wrists: [DVec3; 2],
}

fn lerp(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

impl Waypoint {
    fn blend(&self, o: &Waypoint, s: f64) -> Waypoint {
        Waypoint {
            com_xy: [
                lerp(self.com_xy[0], o.com_xy[0], s),
                lerp(self.com_xy[1], o.com_xy[1], s),
            ],
            pelvis_z: lerp(self.pelvis_z, o.pelvis_z, s),
            torso_pitch: lerp(self.torso_pitch, o.torso_pitch, s),
            wrists: [
                self.wrists[0].lerp(o.wrists[0], s),
                self.wrists[1].lerp(o.wrists[1], s),
            ],
        }
    }
}

/// Up to four waypoints per stage, each with its end time and the task weights of the segment leading to it.
#[derive(Debug, Clone, Copy)]
struct Segment {
    end_s: f64,
    to: Waypoint,
    /// Whether the hands are position-controlled in this segment.
    hands: bool,
    /// Weight of the hand tasks at the segment's start and end (min-jerk between): a stage that frees the arms
    /// fades them out. Dropping the hand tasks at once let the IK snap the rest of the body to its other targets
    /// at its step limit (0.4 rad of hip and waist pitch in 0.2 s), which threw the crouched robot over backwards
    /// as it began to stand (`kino demo`, measured from the recording).
    hand_w: [f64; 2],
    w_pelvis_z: f64,
}

const MAX_SEGMENTS: usize = 4;

/// First SDK index of the joints a carry keeps under this controller's command (waist, then arms).
const HELD_JOINTS: usize = 12;

/// SDK indices of the ankle pitch joints (left, right).
const ANKLE_PITCH: [usize; 2] = [4, 10];

/// SDK indices of the ankle roll joints (left, right).
const ANKLE_ROLL: [usize; 2] = [5, 11];

/// The whole-body keyframe controller.
pub struct KeyframeController {
    pub cfg: WbcConfig,
    wb: WholeBody,
    ik: TaskIk,
    stage: Stage,
    goal_id: u64,
    t: f64,
    start: Waypoint,
    segments: [Option<Segment>; MAX_SEGMENTS],
    feet: [(DVec3, DMat3); 2],
    heading: DMat3,
    posture: [f64; NUM_JOINTS],
    /// Posture at the stage's start and end: interpolated like the task targets (a posture reached in one step
    /// would swing the arms at the step limit, 10 rad/s, and tip the robot).
    posture_from: [f64; NUM_JOINTS],
    posture_to: [f64; NUM_JOINTS],
    holding: bool,
    /// The object's grasp frame when the grasp was made (local grasp points are the squeeze points).
    grasp: Option<GraspFrame>,
    knee_plane: Option<(DVec3, f64)>,
    /// Previous controller's targets minus the reference at entry, faded out over `blend_s`.
    entry_offset: [f64; NUM_JOINTS],
    since_entry: f64,
    squeeze: f64,
    status: WbcStatus,
    cmd: WbcCommand,
    measured: [f64; NQ],
    /// Measured centre of mass at the previous tick and its low-passed velocity (the ankle strategy's D term).
    com_prev: DVec3,
    com_vel: DVec3,
    have_com: bool,
    /// The last tick's task targets (the waypoint before the balance correction and the held-object shift) and
    /// weights. A new stage starts from them, so that no target and no weight jumps at a stage change. Starting
    /// from the reference's own task values instead released at once whatever the previous targets held in
    /// tension (unreachable hand targets pulling the body down, the held-object shift counted twice): hips and
    /// waist swung 0.3–0.4 rad within 50 ms at every stage change, and in `kino demo` that threw the crouched
    /// robot over backwards as it began to stand (measured from the recording).
    last_wp: Option<Waypoint>,
    last_w_pelvis_z: f64,
    /// Where the palms reached at the grasp, in the grasp frame (along the approach, height): a lowering puts the
    /// hands back there rather than at the designed grasp depth, which the arms fall 4–5 cm short of. Aimed at
    /// the unreachable depth, the crouched robot leant on the box through its arms, and fell over backwards when
    /// the box settled flat and slid from under the palms (`kino demo`, from the recordings).
    grasp_reached: Option<(f64, f64)>,
    /// A lowering or a release is under way: the hands' load follows the object onto the floor (picking up, the
    /// load is the object's whole weight from the grasp on, as the lift was tuned).
    putting_down: bool,
    /// The pelvis-height weight the current stage starts from.
    start_w_pelvis_z: f64,
    last_w_hands: f64,
}

/// Height over which a held object's weight passes from the floor to the hands, m.
const CARRIED_OVER_M: f64 = 0.04;

/// The share (0–1) of an object's weight the hands carry, from how high its centre is above where it rests on
/// the floor: none resting upright, all once it is `CARRIED_OVER_M` higher (a box standing on one bottom edge,
/// tipped 15–20°, is 5–7 cm higher and mostly in the hands).
fn carried_share(o: &WbcObject) -> f64 {
    let r = DMat3::from_quat(
        glam::DQuat::from_xyzw(o.quat[1], o.quat[2], o.quat[3], o.quat[0]).normalize(),
    );
    // Resting height: the half extent along the box axis closest to vertical.
    let rest = (0..3)
        .max_by(|&i, &j| r.col(i).z.abs().total_cmp(&r.col(j).z.abs()))
        .map_or(o.half_extents.z, |i| o.half_extents[i]);
    ((o.pos.z - rest) / CARRIED_OVER_M).clamp(0.0, 1.0)
}

fn yaw_frame(r: DMat3) -> DMat3 {
    let x = r.col(0);
    let yaw = x.y.atan2(x.x);
    DMat3::from_rotation_z(yaw)
}

impl KeyframeController {
    pub fn new(model: Model, cfg: WbcConfig) -> Result<Self, WbcError> {
        if !(cfg.object_mass_kg.is_finite() && cfg.object_mass_kg >= 0.0) {
            return Err(WbcError::Config(format!(
                "object_mass_kg must be finite and non-negative, got {}",
                cfg.object_mass_kg
            )));
        }
        let wb = WholeBody::new(model)?;
        let mut q = [0.0; NQ];
        q[3] = 1.0;
        let wp = Waypoint {
            com_xy: [0.0; 2],
            pelvis_z: 0.0,
            torso_pitch: 0.0,
            wrists: [DVec3::ZERO; 2],
        };
        Ok(Self {
            cfg,
            wb,
            ik: TaskIk::new(q, cfg.weights),
            stage: Stage::Hold,
            goal_id: 0,
            t: 0.0,
            start: wp,
            segments: [None; MAX_SEGMENTS],
            feet: [(DVec3::ZERO, DMat3::IDENTITY); 2],
            heading: DMat3::IDENTITY,
            posture: kino_robot::default_pose(),
            posture_from: kino_robot::default_pose(),
            posture_to: kino_robot::default_pose(),
            holding: false,
            grasp: None,
            knee_plane: None,
            entry_offset: [0.0; NUM_JOINTS],
            since_entry: 0.0,
            squeeze: 0.0,
            status: WbcStatus {
                stage: Stage::Hold,
                progress: 0.0,
                holding: false,
                hand_err_m: 0.0,
                com_err_m: 0.0,
                goal_id: 0,
            },
            cmd: WbcCommand::default(),
            measured: q,
            com_prev: DVec3::ZERO,
            com_vel: DVec3::ZERO,
            have_com: false,
            last_wp: None,
            last_w_pelvis_z: 20.0,
            putting_down: false,
            grasp_reached: None,
            start_w_pelvis_z: 20.0,
            last_w_hands: 0.0,
        })
    }

    pub fn status(&self) -> WbcStatus {
        self.status
    }

    /// The object is no longer in the hands although no release let it go (it slipped out, or was taken): the
    /// grasp is forgotten, so that the next keyframe goal with the object is a pick again, not a lift or a lowering
    /// of nothing. The squeeze fades out as after a release.
    pub fn lose_grasp(&mut self) {
        self.holding = false;
        self.grasp = None;
        self.grasp_reached = None;
        self.status.holding = false;
    }

    /// The reference configuration the IK integrates.
    pub fn reference(&self) -> &[f64; NQ] {
        &self.ik.q
    }

    /// Takes over from another controller: the reference starts at the measured configuration, the feet are held
    /// where they stand, and the previous controller's last targets and gains (`last`) set the first command so
    /// that the motor torque does not jump; the difference fades over `blend_s`. The grasp state is kept (a carry hands the box over).
    pub fn enter(
        &mut self,
        qpos: &[f64; NQ],
        last: Option<(&[f64; NUM_JOINTS], &[f64; NUM_JOINTS])>,
    ) {
        let (mid0, heading0) = (self.feet_mid(), self.heading);
        self.ik.q = *qpos;
        self.wb.forward(qpos);
        for s in 0..2 {
            let b = self.wb.frames.feet[s];
            self.feet[s] = (self.wb.body_pos(b), self.wb.body_rot(b));
        }
        self.heading = yaw_frame(self.feet[0].1 + self.feet[1].1);
        // A held object was carried with the robot (the arms kept their grasp targets while walking): its grasp
        // frame moves with the feet, so that a later place puts it down here, not where it was picked up.
        if let (true, Some(g)) = (self.holding, self.grasp.as_mut()) {
            let r = self.heading * heading0.transpose();
            let mid = 0.5 * (self.feet[0].0 + self.feet[1].0);
            let c = r * (g.center - mid0) + mid;
            g.center = DVec3::new(c.x, c.y, g.center.z);
            g.a = r * g.a;
            g.b = r * g.b;
            // Sideways, the box is where the hands hold it now: walking with it (turning, side steps) moves it in
            // the palms, and a place aimed at where it was picked up pushed it 7 cm sideways out of the grip
            // (`kino demo`, from the recording). Along the approach the pick's distance is kept: the knees' plane
            // and the squat's reach are set by it.
            let palms = 0.5 * (self.wb.palm_pos(0) + self.wb.palm_pos(1));
            g.center += g.b * g.b.dot(palms - g.center);
            self.knee_plane = Some((g.a, g.near_face_offset() - self.cfg.knee_clearance_m));
        } else {
            self.knee_plane = None;
        }
        // Holding, the waist and arms start from the targets they were commanded while walking (the grasp's own,
        // kept through the carry), not from where they are: the difference is the squeeze. Started from the
        // measured joints, the hands' targets sat on the faces and the grip went slack for the first second of
        // the place — the box turned in the palms and landed on its side.
        if let (true, Some((t, _))) = (self.holding, last) {
            for (j, &tj) in t.iter().enumerate().skip(HELD_JOINTS) {
                let (lo, hi) = self.wb.limits(j);
                self.ik.q[7 + j] = tj.clamp(lo + 0.02, hi - 0.02);
            }
        }
        self.posture.copy_from_slice(&self.ik.q[7..]);
        self.posture_from = self.posture;
        self.posture_to = self.posture;
        // Hand-over without a torque jump: the previous controller's PD torque kp_prev·(q_prev − q) is what the
        // motors apply now; the first command reproduces it with this controller's gains and feed-forward
        // (kp·offset + τ_g), and the offset then fades out. (Fading the raw target offset instead would scale it
        // by kp/kp_prev — 2.5–6× for a walking policy's gains — and add τ_g on top: the robot was pushed over.)
        let mut tau_g = [0.0; NUM_JOINTS];
        self.wb.gravity_compensation(None, &mut tau_g);
        for j in 0..NUM_JOINTS {
            self.entry_offset[j] = match last {
                Some((t, kp)) if self.cfg.kp[j] > 0.0 => {
                    (kp[j] * (t[j] - qpos[7 + j]) - tau_g[j]) / self.cfg.kp[j]
                        - (self.ik.q[7 + j] - qpos[7 + j])
                }
                _ => 0.0,
            };
        }
        self.since_entry = 0.0;
        self.have_com = false;
        self.last_wp = None;
        self.last_w_pelvis_z = 20.0;
        self.start_w_pelvis_z = 20.0;
        self.last_w_hands = 0.0;
        self.com_vel = DVec3::ZERO;
        self.stage = Stage::Hold;
        self.goal_id = 0;
        self.segments = [None; MAX_SEGMENTS];
        self.start = self.current_waypoint();
        self.t = 0.0;
    }

    fn feet_mid(&self) -> DVec3 {
        0.5 * (self.feet[0].0 + self.feet[1].0)
    }

    fn com_target(&self) -> [f64; 2] {
        let c = self.feet_mid() + self.heading.col(0) * self.cfg.com_ahead_m;
        [c.x, c.y]
    }

    /// The task values of the reference as it is now.
    fn current_waypoint(&mut self) -> Waypoint {
        self.wb.forward(&self.ik.q);
        let c = self.wb.com();
        let pz = self.wb.body_pos(self.wb.frames.pelvis).z;
        let tr = self.heading.transpose() * self.wb.body_rot(self.wb.frames.torso);
        let pitch = (-tr.col(0).z).asin();
        Waypoint {
            com_xy: [c.x, c.y],
            pelvis_z: pz,
            torso_pitch: pitch,
            wrists: [
                self.wb.body_pos(self.wb.frames.wrists[0]),
                self.wb.body_pos(self.wb.frames.wrists[1]),
            ],
        }
    }

    /// Wrist-centre targets that put the palms at `palms` with the hands pointing along the approach.
    fn wrists_for(&self, palms: [DVec3; 2], dir: DVec3) -> [DVec3; 2] {
        // The palm site is 0.08 m along the hand from the wrist centre (the G1 MJCF's left/right_palm sites).
        [palms[0] - 0.08 * dir, palms[1] - 0.08 * dir]
    }

    fn plan(&mut self, goal: &WbcGoal, object: Option<&WbcObject>) {
        let actual = self.current_waypoint();
        self.start = match self.last_wp {
            // Free arms follow the posture regulariser: their targets start where the reference's hands are.
            Some(w) if self.last_w_hands <= 0.0 => Waypoint {
                wrists: actual.wrists,
                ..w
            },
            Some(w) => w,
            None => actual,
        };
        self.start_w_pelvis_z = self.last_w_pelvis_z;
        // First stage after an entry with the object held (a carry handed over): the reference's centre of mass
        // is the robot's own; the nominal target is the one whose held-object shift puts it there.
        if let (None, true, Some(o)) = (self.last_wp, self.holding, object) {
            let k = self.cfg.object_mass_kg / self.wb.mass;
            for (i, p) in [o.pos.x, o.pos.y].into_iter().enumerate() {
                self.start.com_xy[i] = (self.start.com_xy[i] + k * p) / (1.0 + k);
            }
        }
        // The posture regulariser moves on from where it is (a posture stage blends it to the keyframe's joints).
        self.posture_from = self.posture;
        self.posture_to = self.posture;
        self.t = 0.0;
        self.segments = [None; MAX_SEGMENTS];
        let cfg = self.cfg;
        let com = self.com_target();
        let dir = self.heading.col(0);
        let stand_z = goal.root_pos.z.clamp(cfg.pelvis_min_z, 0.76);
        let frame =
            object.map(|o| GraspFrame::of_box(o.pos, o.quat, o.half_extents, self.feet_mid()));
        let cur = self.start;
        let seg = |end_s, to, hands, w_pelvis_z| {
            Some(Segment {
                end_s,
                to,
                hands,
                hand_w: [1.0; 2],
                w_pelvis_z,
            })
        };
        let dur = goal.duration_s.max(0.0);
        // The grasp frame exists exactly while the object is held (set by the pick, cleared by the release).
        let held = self.grasp.filter(|_| self.holding);
        self.putting_down = false;
        self.stage = match (goal.has_object, held, frame) {
            (true, None, Some(f)) => {
                // Reach: hands wide and above the box first, so they come down outside its faces; then press.
                let g = &cfg.grasp;
                let pre = f.palm_points(g, g.clearance);
                let press = f.palm_points(g, -g.squeeze);
                let wide = [
                    f.point(DVec3::new(
                        -f.half.x - 0.05,
                        f.half.y + g.clearance + 0.05,
                        f.half.z + 0.25,
                    )),
                    f.point(DVec3::new(
                        -f.half.x - 0.05,
                        -f.half.y - g.clearance - 0.05,
                        f.half.z + 0.25,
                    )),
                ];
                let t_reach = (dur * 0.7).max(3.5);
                let wp = |wrists, pelvis_z, torso_pitch| Waypoint {
                    com_xy: com,
                    pelvis_z,
                    torso_pitch,
                    wrists,
                };
                self.knee_plane = Some((f.a, f.near_face_offset() - cfg.knee_clearance_m));
                self.segments = [
                    seg(
                        t_reach * 0.4,
                        wp(self.wrists_for(wide, dir), 0.70, 0.0),
                        true,
                        2.0,
                    ),
                    seg(
                        t_reach,
                        wp(self.wrists_for(pre, dir), cfg.pelvis_min_z + 0.05, 0.3),
                        true,
                        0.5,
                    ),
                    seg(
                        t_reach + 1.0,
                        wp(self.wrists_for(press, dir), cfg.pelvis_min_z + 0.05, 0.3),
                        true,
                        0.5,
                    ),
                    seg(
                        t_reach + 1.5,
                        wp(self.wrists_for(press, dir), cfg.pelvis_min_z + 0.05, 0.3),
                        true,
                        0.5,
                    ),
                ];
                self.grasp = Some(f);
                Stage::Pick
            }
            (true, Some(g0), _) => {
                // Vertical from the goal. Horizontally a lift ends at one carrying point ahead of the feet, whatever
                // the reach of the pick was (the lift's stance, and the walking policy's load, are then the same
                // every time); a lowering stays above where the box was grasped (the feet do not move).
                let lift = (goal.object_pos.z - g0.center.z).clamp(-0.5, cfg.max_lift_m);
                let up = lift > 0.05;
                let mut c = g0.center + DVec3::Z * lift;
                if up {
                    let mid = self.feet_mid();
                    let p = mid + g0.a * cfg.carry_ahead_m;
                    c = DVec3::new(p.x, p.y, c.z);
                }
                // Never below resting on the floor.
                c.z = c.z.max(g0.half.z);
                let reached = self.grasp_reached.filter(|_| !up);
                let press_at = |f: GraspFrame| match reached {
                    Some((x, z)) => {
                        let y = f.half.y - cfg.grasp.squeeze;
                        [f.point(DVec3::new(x, y, z)), f.point(DVec3::new(x, -y, z))]
                    }
                    None => f.palm_points(&cfg.grasp, -cfg.grasp.squeeze),
                };
                let moved = g0.moved_to(c);
                let press = press_at(moved);
                let (pz, w_z, pitch) = if up {
                    (
                        stand_z.max(cfg.lift_pelvis_z),
                        cfg.lift_pelvis_weight,
                        cfg.lift_torso_pitch,
                    )
                } else {
                    (cfg.pelvis_min_z + 0.05, 0.5, 0.3)
                };
                let end = Waypoint {
                    com_xy: com,
                    pelvis_z: pz,
                    torso_pitch: pitch,
                    wrists: self.wrists_for(press, dir),
                };
                let d = dur.max(2.5);
                self.putting_down = !up;
                if up {
                    self.segments[0] = seg(d, end, true, w_z);
                } else {
                    // Lowering: first bend at the hips with the knees nearly straight, until the box is a little
                    // above the floor, then squat. The box hangs from the two palm contacts (a hinge through
                    // them) and rests on the upper thighs, tipped 15–19° far end down after a walk; squatting at
                    // once raised the thighs into its near bottom edge and turned it onto its far face
                    // (rt_tests/tests/wbc_carry.rs, 10 of 10 runs). Bent at the hips first, its far bottom edge
                    // meets the floor while the thighs are still low, and the squat then lays it flat about
                    // that edge. The hinge keeps the knees straight enough (pelvis 0.68 m, torso 0.75 rad): with
                    // the pelvis at 0.62 m (torso 0.5) the thighs (hip-yaw links) came up under the box's near
                    // bottom edge, tipped it further in the palms and it slipped out forward onto its side
                    // (MuJoCo's contacts in the recordings; 20 of 100 `kino eval` trials). The deeper bend (0.75
                    // rad, from 0.6) takes the hands lower before the squat: place 0.91 → 0.96 over the same 100
                    // trials. Moving the box 6 cm further out instead made it worse (33 of 43).
                    let hinge_c = moved.moved_to(c + DVec3::Z * cfg.place_hinge_above_m);
                    let hinge_press = press_at(hinge_c);
                    let hinge = Waypoint {
                        com_xy: com,
                        pelvis_z: cfg.place_hinge_pelvis_z,
                        torso_pitch: cfg.place_hinge_torso_pitch,
                        wrists: self.wrists_for(hinge_press, dir),
                    };
                    self.segments[0] = seg(
                        d * cfg.place_hinge_fraction,
                        hinge,
                        true,
                        cfg.lift_pelvis_weight,
                    );
                    self.segments[1] = seg(d, end, true, w_z);
                }
                Stage::MoveObject
            }
            (false, Some(held), _) => {
                // The hands open outwards from where they are commanded to hold the box, in the frame the grasp
                // moved in with the robot — not from the observed pose, which is in another frame when the robot's
                // pose is an estimate (off by its drift: one hand pushed the box while letting go).
                let f = held;
                self.putting_down = true;
                let out = f.b * (cfg.grasp.clearance + cfg.grasp.squeeze);
                let open_wrists = [cur.wrists[0] + out, cur.wrists[1] - out];
                let back = [
                    open_wrists[0] - f.a * 0.15 + DVec3::Z * 0.1,
                    open_wrists[1] - f.a * 0.15 + DVec3::Z * 0.1,
                ];
                self.segments[0] = seg(
                    1.0,
                    Waypoint {
                        wrists: open_wrists,
                        ..cur
                    },
                    true,
                    0.5,
                );
                self.segments[1] = seg(
                    dur.max(2.5),
                    Waypoint {
                        com_xy: com,
                        pelvis_z: stand_z,
                        torso_pitch: 0.0,
                        wrists: back,
                    },
                    true,
                    5.0,
                );
                Stage::Release
            }
            _ => {
                // The knee plane stays (standing up beside a box just put down); the next entry clears it. The
                // regulariser moves on from where it is.
                self.grasp = None;
                self.grasp_reached = None;
                self.posture_to = goal.q;
                // The hands keep their place while their weight fades out; the posture regulariser takes the arms.
                self.segments[0] = seg(
                    dur.max(2.0),
                    Waypoint {
                        com_xy: com,
                        pelvis_z: stand_z,
                        torso_pitch: 0.0,
                        ..cur
                    },
                    true,
                    20.0,
                )
                .map(|s| Segment {
                    hand_w: [1.0, 0.0],
                    ..s
                });
                Stage::Posture
            }
        };
        // Hand tasks fade in from the weight they had (free arms: 0), like every other task target: switched on at
        // once, the hand-direction task turned hanging arms at the IK's step limit.
        let w0 = self.last_w_hands;
        if let Some(s) = self.segments[0].as_mut().filter(|s| s.hands) {
            s.hand_w[0] = w0;
        }
        self.goal_id = goal.id;
    }

    /// The waypoint at `t`, its segment, the segment's min-jerk phase and the pelvis-height weight (blended from
    /// the previous segment's, like the targets).
    fn segment_at(&self, t: f64) -> (Waypoint, Option<Segment>, f64, f64) {
        let mut from = self.start;
        let mut w_from = self.start_w_pelvis_z;
        let mut t0 = 0.0;
        for s in self.segments.iter().flatten() {
            if t <= s.end_s {
                let u = min_jerk((t - t0) / (s.end_s - t0).max(1e-9));
                return (
                    from.blend(&s.to, u),
                    Some(*s),
                    u,
                    lerp(w_from, s.w_pelvis_z, u),
                );
            }
            from = s.to;
            w_from = s.w_pelvis_z;
            t0 = s.end_s;
        }
        let last = self.segments.iter().flatten().last().copied();
        (from, last, 1.0, w_from)
    }

    fn total_s(&self) -> f64 {
        self.segments
            .iter()
            .flatten()
            .last()
            .map_or(0.0, |s| s.end_s)
    }

    /// One control tick. Allocation-free.
    pub fn tick(&mut self, input: &WbcInput) -> &WbcCommand {
        self.measured = *input.qpos;
        if let Some(g) = input.goal {
            if g.id != self.goal_id {
                self.plan(g, input.object);
            }
        }
        self.t += input.dt;
        self.since_entry += input.dt;
        let (wp, seg, u_seg, w_pelvis_z) = self.segment_at(self.t);
        let total = self.total_s();
        let progress = if total > 0.0 {
            (self.t / total).min(1.0)
        } else {
            1.0
        };
        let u = min_jerk(progress);
        for j in 0..NUM_JOINTS {
            self.posture[j] = lerp(self.posture_from[j], self.posture_to[j], u);
        }

        // Balance: the measured centre of mass against the reference's.
        self.wb.forward(&self.measured);
        let c_meas = self.wb.com();
        let palms_meas = [self.wb.palm_pos(0), self.wb.palm_pos(1)];
        self.wb.forward(&self.ik.q);
        let c_ref = self.wb.com();
        // Measured centre-of-mass velocity, low-passed (τ = 20 ms): the derivative term of the balance feedback.
        let c_vel = if self.have_com {
            (c_meas - self.com_prev) / input.dt
        } else {
            DVec3::ZERO
        };
        self.com_prev = c_meas;
        self.have_com = true;
        let a = (input.dt / 0.02).min(1.0);
        self.com_vel = self.com_vel + (c_vel - self.com_vel) * a;
        let lim = self.cfg.balance_limit_m;
        let kb = self.cfg.balance_gain;
        let corr = [
            (kb * (c_meas.x - c_ref.x)).clamp(-lim, lim),
            (kb * (c_meas.y - c_ref.y)).clamp(-lim, lim),
        ];
        // The share of the object's weight in the hands while putting it down: all of it in the air, none once it
        // rests on the floor (the feed-forward and the centre-of-mass shift below otherwise hold 2 kg that the
        // floor already carries).
        let carried = match (self.holding, input.object) {
            (true, Some(o)) if self.putting_down => carried_share(o),
            (true, Some(_)) => 1.0,
            _ => 0.0,
        };
        // A held object moves the robot-and-object centre of mass towards it: the robot's own centre of mass is
        // placed so that the combined one is on the target.
        let held_shift = match (self.holding, input.object) {
            (true, Some(o)) => {
                let m = self.cfg.object_mass_kg * carried;
                let k = m / self.wb.mass;
                [k * (o.pos.x - wp.com_xy[0]), k * (o.pos.y - wp.com_xy[1])]
            }
            _ => [0.0; 2],
        };
        let heading = self.heading;
        let pitch_rot = heading * DMat3::from_rotation_y(wp.torso_pitch);
        let hands = seg.is_some_and(|s| s.hands);
        let w_hands = match seg {
            Some(s) if s.hands => lerp(s.hand_w[0], s.hand_w[1], u_seg),
            _ => 0.0,
        };
        self.last_wp = Some(wp);
        self.last_w_pelvis_z = w_pelvis_z;
        self.last_w_hands = w_hands;
        let targets = TaskTargets {
            feet: self.feet,
            com_xy: [
                wp.com_xy[0] - corr[0] - held_shift[0],
                wp.com_xy[1] - corr[1] - held_shift[1],
            ],
            pelvis_z: wp.pelvis_z,
            w_pelvis_z,
            pelvis_min_z: self.cfg.pelvis_min_z,
            pelvis_rot: heading,
            torso_rot: pitch_rot,
            wrists: if hands { Some(wp.wrists) } else { None },
            hand_dir: heading.col(0),
            w_hand_dir: 1.0,
            w_hands,
            knee_plane: self.knee_plane,
            posture: self.posture,
            w_posture: 0.02,
        };
        if self.stage != Stage::Hold {
            self.ik.step(&mut self.wb, &targets);
        }

        // The grasp is made when the pressing segment ends with both palms near their targets.
        let mut hand_err = 0.0f64;
        if hands {
            let dir = heading.col(0);
            for (s, p) in palms_meas.iter().enumerate() {
                hand_err = hand_err.max((*p - (wp.wrists[s] + 0.08 * dir)).length());
            }
        }
        match self.stage {
            Stage::Pick
                if progress >= 1.0 && !self.holding && hand_err < self.cfg.grasp_tolerance_m =>
            {
                self.holding = true;
                self.grasp_reached = self.grasp.map(|g| {
                    let (l, r) = (g.local(palms_meas[0]), g.local(palms_meas[1]));
                    (0.5 * (l.x + r.x), 0.5 * (l.z + r.z))
                });
            }
            Stage::Release
                if self.holding && self.segments[0].is_some_and(|s| self.t >= s.end_s) =>
            {
                self.holding = false;
                self.grasp = None;
                self.grasp_reached = None;
            }
            _ => {}
        }
        // Squeeze from the pressing segment on, while holding; off while letting go.
        let pressing = match self.stage {
            Stage::Pick => self.segments[1].is_some_and(|s| self.t > s.end_s),
            Stage::MoveObject => self.holding,
            _ => false,
        };
        let target_squeeze = if pressing { 1.0 } else { 0.0 };
        self.squeeze += (target_squeeze - self.squeeze).clamp(-2.0 * input.dt, 2.0 * input.dt);

        // Feed-forward at the measured configuration.
        self.wb.forward(&self.measured);
        let mut tau = [0.0; NUM_JOINTS];
        let load = if self.holding {
            input
                .object
                .map(|o| (self.cfg.object_mass_kg * carried, o.pos))
        } else {
            None
        };
        self.wb.gravity_compensation(load, &mut tau);
        if self.squeeze > 0.0 {
            let b = self.grasp.map_or(heading.col(1), |g| g.b);
            let f = self.cfg.squeeze_n * self.squeeze;
            self.wb.palm_force_torques([-b * f, b * f], &mut tau);
        }

        // Ankle strategy: the joints' PD makes the crouched robot a compliant inverted pendulum whose slow
        // divergence the reference alone does not stop; the ankles add a torque against the measured centre of
        // mass error and velocity (heading frame), split over both feet.
        {
            // Error and velocity in the heading frame: x ahead, y to the left.
            let des = [wp.com_xy[0] - held_shift[0], wp.com_xy[1] - held_shift[1]];
            let err = DVec3::new(c_meas.x - des[0], c_meas.y - des[1], 0.0);
            let vel = DVec3::new(self.com_vel.x, self.com_vel.y, 0.0);
            let (e, v) = (heading.transpose() * err, heading.transpose() * vel);
            let t_ank = (self.cfg.ankle_kp * e.x + self.cfg.ankle_kd * v.x) * 0.5;
            for &j in &ANKLE_PITCH {
                tau[j] += t_ank;
            }
            let m = self.cfg.ankle_roll_max_nm;
            let t_roll =
                (-(self.cfg.ankle_roll_kp * e.y + self.cfg.ankle_roll_kd * v.y) * 0.5).clamp(-m, m);
            for &j in &ANKLE_ROLL {
                tau[j] += t_roll;
            }
        }
        let fade = if self.cfg.blend_s > 0.0 {
            (1.0 - self.since_entry / self.cfg.blend_s).max(0.0)
        } else {
            0.0
        };
        for j in 0..NUM_JOINTS {
            self.cmd.q[j] = self.ik.q[7 + j] + fade * self.entry_offset[j];
            self.cmd.dq[j] = 0.0;
            self.cmd.kp[j] = self.cfg.kp[j];
            self.cmd.kd[j] = self.cfg.kd[j];
            let lim = JOINTS[j].effort;
            self.cmd.tau[j] = tau[j].clamp(-lim, lim);
        }
        let ct = targets.com_xy;
        self.status = WbcStatus {
            stage: self.stage,
            progress,
            holding: self.holding,
            hand_err_m: hand_err,
            com_err_m: ((c_meas.x - ct[0]).powi(2) + (c_meas.y - ct[1]).powi(2)).sqrt(),
            goal_id: self.goal_id,
        };
        &self.cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn box_at(z: f64, pitch: f64) -> WbcObject {
        let q = glam::DQuat::from_rotation_y(pitch);
        WbcObject {
            pos: DVec3::new(0.5, 0.0, z),
            quat: [q.w, q.x, q.y, q.z],
            half_extents: DVec3::new(0.2355, 0.2295, 0.204),
        }
    }

    #[test]
    fn the_hands_carry_none_of_a_box_resting_on_the_floor_and_all_of_one_in_the_air() {
        assert_eq!(carried_share(&box_at(0.204, 0.0)), 0.0);
        assert!((carried_share(&box_at(0.224, 0.0)) - 0.5).abs() < 1e-9);
        assert_eq!(carried_share(&box_at(0.60, 0.0)), 1.0);
        // Standing on its far bottom edge, tipped 20°: its centre is 5.6 cm above resting, mostly in the hands.
        let t = 20f64.to_radians();
        let z = 0.2355 * t.sin() + 0.204 * t.cos();
        assert_eq!(carried_share(&box_at(z, t)), 1.0);
        // On its side the resting height is the half depth, not the half height.
        assert_eq!(
            carried_share(&box_at(0.2355, std::f64::consts::FRAC_PI_2)),
            0.0
        );
    }
}
