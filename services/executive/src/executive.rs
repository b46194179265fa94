//! The executive's decision loop as a pure function of its inputs.

use ipc_schemas::{goal_kind, ControlStatus, Goal, ObjectFrame, ObjectState, RobotState};
use kino_keyframes::library::Library;
use serde::Serialize;

use crate::journal::Entry;
use crate::realize::{RealizeError, Realizer};
use crate::BuiltinPlanner;
use ipc_schemas::geom::{
    from_heading_frame, quat_mul, quat_rotate, quat_yaw_of, to_heading_frame, yaw_quat,
    yaw_quat_f32,
};
use ipc_schemas::{GoalErrors, PlannerContext, Pose2};

/// A validated planner choice.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Choice {
    pub keyframe: String,
    pub object_to_manipulate: bool,
    pub task_complete: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error("planner unreachable: {0}")]
    Unreachable(String),
    #[error("planner reply invalid: {0}")]
    InvalidReply(String),
    #[error("keyframe library: {0}")]
    Library(String),
}

/// Chooses the next keyframe.
pub trait Planner {
    fn name(&self) -> &str;
    fn next(&mut self, instruction: &str, ctx: &PlannerContext) -> Result<Choice, PlannerError>;
    fn reset(&mut self) {}
}

/// Thresholds and limits of the loop.
#[derive(Debug, Clone, Serialize)]
pub struct ExecutiveConfig {
    /// Minimum time a goal is held before the next request, s (the paper's minimum goal time).
    pub min_goal_s: f64,
    /// A goal not reached within this time failed, s.
    pub goal_timeout_s: f64,
    /// The whole task, s.
    pub task_timeout_s: f64,
    /// Goal reached: root (m), joint RMSE (rad), object (m).
    pub root_tol_m: f64,
    pub joint_tol_rad: f64,
    pub object_tol_m: f64,
    /// An intermediate locomotion goal is passed within this distance, m.
    pub waypoint_tol_m: f64,
    /// Object stationary: speed below this, m/s.
    pub object_still_mps: f64,
    /// Invalid or failed planner replies in a row before falling back to the built-in planner.
    pub max_planner_failures: u32,
    /// Wait after a failed planner request before asking again, s (a planner that fails at once is not hammered
    /// at the loop rate).
    pub planner_retry_s: f64,
    /// Failed goals in total before the task is abandoned.
    pub max_goal_failures: u32,
    /// Success criterion of the paper: object within this distance of the target, m.
    pub success_radius_m: f64,
    /// A robot whose pelvis is below this height has fallen, m: no goal is reached from the floor.
    pub fallen_below_m: f64,
    /// Goals for a whole-body controller that manipulates standing where it is (`control --wbc`); `None`: goals
    /// are the retargeted keyframes as they are (a controller that tracks whole-body poses, the kinematic plant).
    pub whole_body: Option<WholeBodyReach>,
}

/// What a whole-body controller that keeps its feet where they stand can reach, m (the figures of
/// `kino_wbc::WbcConfig::default()`, measured with the 29-DoF G1 in MuJoCo; a test keeps them equal).
///
/// The library's keyframes come from a human clip: its stand-off (pelvis 0.31 m from the box centre, the box's near
/// face 0.08 m ahead of the pelvis) puts the G1's knees into the box. So for this controller the executive keeps
/// the keyframe's posture and heights but places the root where the controller can act: the approach ends
/// `standoff_m` from the object's centre, square to its nearest face (the walking policy stops 2–3 cm short of a
/// goal; the controller's picks are measured with the pelvis 0.48–0.52 m from the centre, and the carry test
/// walks to 0.52 m); pick, lift, place, release and stand keep
/// the root where the robot stands; the carry ends `standoff_m` short of the target, since the controller lowers
/// the box back to where it was picked relative to the feet (it carries it closer, `carry_ahead_m`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WholeBodyReach {
    pub standoff_m: f64,
    pub carry_ahead_m: f64,
    pub max_lift_m: f64,
    /// The lift asked for, m (the carries measured in rt_tests/tests/wbc_carry.rs lift the box 0.40 m; at the
    /// controller's 0.45 m limit the later place fell more often).
    pub lift_m: f64,
    /// Root tolerance of a walk carrying the object, m: the loaded walking policy stops 0.08–0.16 m from the goal
    /// (measured in these runs; unloaded it stops within 0.06 m).
    pub carry_tol_m: f64,
    /// A carry ends only with its heading within [`CARRY_HEADING_TOL_RAD`], or where the box would be put down within
    /// this of the target, m: the controller lowers it where it was picked relative to the feet, so the heading
    /// counts as much as the position (a carry judged by the root alone ended 40–45° short of a turn it had to make,
    /// and the box went down 0.36–0.40 m from the target, five times over, in
    /// `kino eval --sim mujoco --first 21 --trials 1`).
    pub place_tol_m: f64,
    /// Duration of the lowering, s. Measured 2026-12-17: with 4 s the robot fell at the release in 21 of 30 runs
    /// of rt_tests/tests/wbc_carry.rs (1 of 30 with 2.5 s); in `kino demo` the place succeeded in 9 of the 10 runs
    /// (of 14) that carried the box there with 2.5 s, 3 of 6 with 4 s (stop 23).
    pub place_s: f64,
}

impl Default for WholeBodyReach {
    fn default() -> Self {
        Self {
            standoff_m: 0.52,
            carry_ahead_m: 0.42,
            max_lift_m: 0.45,
            lift_m: 0.40,
            carry_tol_m: 0.2,
            place_tol_m: 0.12,
            place_s: 2.5,
        }
    }
}

impl Default for ExecutiveConfig {
    fn default() -> Self {
        Self {
            min_goal_s: 1.0,
            goal_timeout_s: 30.0,
            task_timeout_s: 300.0,
            root_tol_m: 0.12,
            joint_tol_rad: 0.15,
            object_tol_m: 0.15,
            waypoint_tol_m: 0.25,
            object_still_mps: 0.05,
            max_planner_failures: 3,
            planner_retry_s: 1.0,
            max_goal_failures: 8,
            success_radius_m: 0.3,
            fallen_below_m: 0.3,
            whole_body: None,
        }
    }
}

/// What happened to one chosen keyframe.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct StageRecord {
    pub name: String,
    pub start_s: f64,
    pub end_s: Option<f64>,
    pub succeeded: Option<bool>,
    pub goals: usize,
    pub root_err_m: Option<f64>,
    pub joint_rmse_rad: Option<f64>,
    pub object_err_m: Option<f64>,
    pub planner_ms: f64,
    pub planner: String,
    pub note: Option<String>,
}

/// The task's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Summary {
    pub task_complete: bool,
    pub success: bool,
    pub object_error_m: Option<f64>,
    pub keyframes: Vec<StageRecord>,
    pub planner_requests: usize,
    pub planner_p50_ms: f64,
    pub planner_max_ms: f64,
    pub invalid_replies: u32,
    /// Planner requests that ended without a decision (timeouts, unreachable, invalid), over the whole task.
    pub planner_failures: u32,
    pub fallback_used: bool,
    pub timed_out: bool,
    pub abandoned: Option<String>,
    pub duration_s: f64,
    /// Times this task was resumed from its journal by a restarted executive.
    #[serde(default)]
    pub resumes: u32,
}

/// One step's inputs (latest samples).
#[derive(Clone, Copy, Default)]
pub struct Inputs<'a> {
    pub now_s: f64,
    pub state: Option<&'a RobotState>,
    pub status: Option<&'a ControlStatus>,
    pub object: Option<&'a ObjectState>,
}

struct Active {
    record: usize,
    goals: Vec<Goal>,
    index: usize,
    goal_start_s: f64,
    /// With a whole-body controller: the stage's object rule, which replaces the root criterion (see
    /// [`HeldRule`]); `None`: the root is a criterion.
    held: Option<HeldRule>,
    /// Since when the controller has been following the goal (not still realising it).
    following_since_s: Option<f64>,
}

/// A stage of a whole-body controller that keeps its feet: the pelvis height and its sway are that controller's
/// choice (its IK trades them for the hands), so the root error is reported but the stage is judged by the object,
/// as the backend measures it: grasped, held or let go, and where it is. A carry is judged by both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeldRule {
    /// Pick: both hands on the object at the end (it may still rest on the floor: the pick ends as it leaves it).
    Grasped,
    /// Lift: held (off the floor, touched by nothing but the robot) at the end.
    Held,
    /// Place: within the object tolerance of the goal, held or not.
    Any,
    /// Release: no longer held.
    Released,
    /// Carry: still held, the root within [`WholeBodyReach::carry_tol_m`] of the goal, and the heading within
    /// [`CARRY_HEADING_TOL_RAD`] or the place point (where the box would be put down) within
    /// [`WholeBodyReach::place_tol_m`] of the target.
    Carried,
}

/// The executive.
/// A perceived pose older than this counts as out of sight, ms (perception publishes at 50 Hz and sees the tags
/// at the camera's 5–30 Hz).
const OUT_OF_SIGHT_MS: u32 = 500;

/// A perceived pose is planned with once it has held without a jump for this long, s; a jump is a change of more
/// than [`PERCEIVED_JUMP_M`] between two observations. The head camera's first detections of a tag seen at a grazing
/// angle can be the mirror solution of the planar pose (the box 0.4 m off, yaw 126°, on its side: trial 38 of seed
/// 1), and the approach planned from the first sight stood the robot 18° off the box's face — it fell in the crouch.
/// The simulator's truth and motion capture are planned with at once.
const PERCEIVED_SETTLE_S: f64 = 1.0;
/// See [`PERCEIVED_SETTLE_S`], m (an object carried at 0.5 m/s moves 1 cm between the executive's 50 Hz steps).
const PERCEIVED_JUMP_M: f64 = 0.1;

/// A lost object makes the robot stand up to look for it when its root is lower than this, m (crouched: the G1
/// stands with its pelvis at 0.74–0.79 m).
const LOOK_BELOW_ROOT_Z: f32 = 0.65;

/// A standing robot that has not seen the object for this long turns in place to look for it, s (the head camera's
/// first detection comes within a second of the object entering its view).
const SEARCH_AFTER_S: f64 = 3.0;
/// The headings a look-around visits, degrees from where the robot faced when it began: nearest first, left and
/// right in turn, 50° apart (under the head camera's horizontal field, 54° at 640×480 with a 42° vertical field,
/// so neighbouring views overlap) — seven views cover the whole turn.
const SEARCH_HEADINGS_DEG: [f64; 7] = [50.0, -50.0, 100.0, -100.0, 150.0, -150.0, 180.0];
/// Turns before the robot stops looking.
const SEARCH_TURNS: u32 = SEARCH_HEADINGS_DEG.len() as u32;

/// An object lost this near the robot (horizontally, from the pelvis) is under the head camera's view or behind the
/// hands, m: the robot steps back from it before it turns to look. A box that slipped out of the hands in a lift
/// lay 0.5 m ahead of the feet with its top tag cut by the image's lower edge and behind the forearms, and seven
/// turns on the spot never saw it (`kino eval --perception`, trial 0 of seed 1); at the approach's 0.58 m stand-off
/// with the arms down it is seen.
const LOOK_NEAR_M: f64 = 0.9;
/// Where the robot steps back to, from where the object was last seen, m.
const STEP_BACK_TO_M: f64 = 1.1;
/// After a full turn without seeing the object, the robot walks this far ahead (toward where it first faced) and
/// turns once more, m. The head camera looks down steeply (the D435 on the G1's head): standing, it sees the floor
/// from about 0.4 m to 2 m, and a box 2.24 m away at −33° (trial 15 of seed 1; the paper's layouts reach 2.3 m)
/// was seen in 3 of 1201 frames, at the upper edge while the robot turned, and never tracked.
const SEARCH_ADVANCE_M: f64 = 1.0;

/// A carry near its goal counts as arrived below this base speed (low-passed, [`BASE_SPEED_TAU_S`]), m/s (stepping
/// in place sways at 0.02–0.1).
const CARRY_ARRIVED_MPS: f64 = 0.15;

/// Time constant of the executive's base-speed filter, s: the loaded walk's speed swings 0.07–0.26 m/s within a
/// step, and one sample under [`CARRY_ARRIVED_MPS`] ended a carry still walking at 0.2 m/s (kino demo).
const BASE_SPEED_TAU_S: f64 = 0.5;

/// Heading tolerance of a carry, rad (see [`WholeBodyReach::place_tol_m`]): 15° at the 0.5 m stand-off puts the box
/// down 0.14 m to the side. Not tighter: a carry ending at rest outside its tolerance fails and is walked again.
const CARRY_HEADING_TOL_RAD: f32 = 15.0 * std::f32::consts::PI / 180.0;

/// Heading tolerance of the last goal of an approach, rad: the pursuit turns the robot the rest of the way.
const APPROACH_HEADING_TOL_RAD: f32 = 10.0 * std::f32::consts::PI / 180.0;

/// |heading of the robot − heading of the goal|, rad, in [0, π].
fn heading_error(state: &RobotState, goal: &Goal) -> f32 {
    ipc_schemas::geom::angle_diff(quat_yaw_of(&state.root_quat), quat_yaw_of(&goal.root_quat)).abs()
        as f32
}

/// A locomotion goal this near is stepped to directly when its planned path loops, m (see [`direct_step`]).
const DIRECT_STEP_MAX_M: f32 = 1.0;
/// A path loops when it turns more than the heading change it must make plus this, rad.
const LOOP_EXCESS_TURN_RAD: f32 = std::f32::consts::FRAC_PI_2;

/// Whether to replace the planned path by one direct goal, and why (the log line).
///
/// A curvature-bounded (Dubins) path to a pose less than two turning radii to the side of the robot is a loop: in
/// the eval's layouts an approach ending 0.5 m to the side and a carry to a target beside the pick turned through
/// 300–400° (the box slid out of the palms in the turn, or the robot arrived turning and crouched 18° off the box
/// and fell). The paper bounds curvature because its policy was trained on such paths; the walking policy here
/// takes (vx, vy, wz) commands over its whole training range (forward, sideways and turning at once; the
/// holosoma contract's command ranges), so a short reposition is a side step while turning, not a loop.
pub fn direct_step(start: [f32; 3], end: [f32; 3], path: &[[f32; 3]]) -> Option<String> {
    let d = (end[0] - start[0]).hypot(end[1] - start[1]);
    if d.is_nan() || d > DIRECT_STEP_MAX_M || path.len() < 2 {
        return None;
    }
    let mut turn = 0.0f32;
    let mut prev = start[2];
    for p in path {
        turn += ipc_schemas::geom::wrap_pi_f32(p[2] - prev).abs();
        prev = p[2];
    }
    let needed = ipc_schemas::geom::wrap_pi_f32(end[2] - start[2]).abs();
    (turn > needed + LOOP_EXCESS_TURN_RAD).then(|| {
        format!(
            "the planned path turns {:.0}° for a {d:.2} m move needing {:.0}°: stepping there directly",
            turn.to_degrees(),
            needed.to_degrees()
        )
    })
}

pub struct Executive<R: Realizer> {
    cfg: ExecutiveConfig,
    library: Library,
    planner: Box<dyn Planner>,
    fallback: Option<BuiltinPlanner>,
    using_fallback: bool,
    realizer: R,
    instruction: String,
    target: [f64; 4],
    active: Option<Active>,
    next_goal_id: u64,
    ctx: PlannerContext,
    records: Vec<StageRecord>,
    latencies_ms: Vec<f64>,
    invalid_replies: u32,
    planner_failures: u32,
    planner_failures_total: u32,
    goal_failures: u32,
    complete: bool,
    abandoned: Option<String>,
    start_s: Option<f64>,
    last_object: Option<(f64, [f64; 3])>,
    object_speed: f64,
    /// Horizontal base speed low-passed with τ = [`BASE_SPEED_TAU_S`], m/s, and when it was last updated.
    base_speed: f64,
    base_speed_at: Option<f64>,
    /// What was last said about where the object's pose comes from: its source, and whether it was out of sight
    /// (a perceived pose older than [`OUT_OF_SIGHT_MS`]); `None` while no pose is observed.
    object_view: Option<(u8, bool)>,
    /// The robot stood up to look for the lost object (once per loss).
    looked_for_object: bool,
    /// Since when the object has not been observed, and the look-around turns made since it was last seen.
    unseen_since_s: Option<f64>,
    search_turns: u32,
    /// The heading the look-around started from, rad.
    search_from_yaw: f64,
    /// Where the object was last observed (x, y), and whether the robot has stepped back from there to look for it
    /// since it was lost.
    last_seen_xy: Option<[f64; 2]>,
    stepped_back: bool,
    /// Since when the perceived pose has held without a jump ([`PERCEIVED_SETTLE_S`]); `None` while unobserved.
    settled_since_s: Option<f64>,
    /// The look-around has walked ahead once ([`SEARCH_ADVANCE_M`]) since the object was lost.
    search_advanced: bool,
    /// The last carry arrived while the robot still stepped (see [`CARRY_ARRIVED_MPS`]).
    carry_arrived: bool,
    /// Where the object was relative to the robot when the pick was asked for (heading frame, x ahead, y left), m:
    /// a whole-body controller puts it down there relative to the feet.
    pick_offset: Option<[f64; 2]>,
    /// Both hands touch the object (as the backend reports its contacts).
    object_grasped: bool,
    /// Half extents of the object as last observed (the retargeter scales keyframes with them).
    object_half: Option<[f32; 3]>,
    /// No planner request before this time (back-off after a failed request).
    retry_after_s: f64,
    last_now_s: f64,
    done_s: Option<f64>,
    /// The object frame of the last whole-body retarget and the library frame it matched: keyframes that move a
    /// held object (lift) are placed by the same planar transform, since the object is in the hands, not where it
    /// was last seen.
    held_transform: Option<(ObjectFrame, [f64; 3], [f64; 4])>,
    log: Vec<String>,
    /// Journal entries not yet written (the caller appends them: the decision loop does no I/O).
    journal_out: Vec<Entry>,
    /// Resuming: the task time the journal had reached, and its last stage's view of the object (held or not)
    /// with the stage's name, checked against the first observation of the object.
    resume_elapsed_s: Option<f64>,
    resume_check: Option<(bool, String)>,
    /// Resuming: the stage that was under way when the executive stopped (its journaled goals), adopted once
    /// control's status shows which goal it follows.
    in_flight: Option<InFlight>,
    resumes: u32,
}

/// A journaled stage that had begun and not finished.
struct InFlight {
    record: StageRecord,
    goals: Vec<Goal>,
    held: Option<HeldRule>,
}

/// What [`Executive::resume`] found in a journal.
#[derive(Debug, Clone, PartialEq)]
pub enum Resume {
    /// Empty, or another task's: start from the beginning.
    Fresh,
    /// Continue after `stages` finished stages (the last one named).
    Resumed {
        stages: usize,
        after: Option<String>,
    },
    /// The task had ended: its summary.
    Done(Box<Summary>),
}

/// Control's errors as context: non-finite values (no object, no measurement) are absent, not NaN.
/// A root or joint error control could not measure makes the errors unknown (never zero: that would read as
/// "reached").
fn finite_errors(e: [f64; 3]) -> Option<GoalErrors> {
    (e[0].is_finite() && e[1].is_finite()).then(|| GoalErrors {
        root_m: e[0],
        joint_rmse_rad: e[1],
        object_m: e[2].is_finite().then_some(e[2]),
    })
}

impl<R: Realizer> Executive<R> {
    /// `target` is where the object must end: x, y, z (centre height), yaw. A non-finite z means "at the height the
    /// object rests at": it is taken from the first observation of the object while it is not held.
    pub fn new(
        cfg: ExecutiveConfig,
        library: Library,
        planner: Box<dyn Planner>,
        fallback: Option<BuiltinPlanner>,
        realizer: R,
        instruction: &str,
        target: [f64; 4],
    ) -> Self {
        Self {
            cfg,
            library,
            planner,
            fallback,
            using_fallback: false,
            realizer,
            instruction: instruction.to_string(),
            target,
            active: None,
            next_goal_id: 1,
            ctx: PlannerContext {
                target_object: target.iter().all(|v| v.is_finite()).then_some(target),
                ..Default::default()
            },
            records: Vec::new(),
            latencies_ms: Vec::new(),
            invalid_replies: 0,
            planner_failures: 0,
            planner_failures_total: 0,
            goal_failures: 0,
            complete: false,
            abandoned: None,
            start_s: None,
            last_object: None,
            object_speed: 0.0,
            base_speed: 0.0,
            base_speed_at: None,
            // Nothing said yet: the first view, observed or not, is announced.
            object_view: Some((u8::MAX, false)),
            looked_for_object: false,
            unseen_since_s: None,
            search_turns: 0,
            search_from_yaw: 0.0,
            last_seen_xy: None,
            stepped_back: false,
            settled_since_s: None,
            search_advanced: false,
            carry_arrived: false,
            pick_offset: None,
            object_grasped: false,
            object_half: None,
            retry_after_s: f64::NEG_INFINITY,
            last_now_s: 0.0,
            done_s: None,
            held_transform: None,
            log: Vec::new(),
            journal_out: Vec::new(),
            resume_elapsed_s: None,
            resume_check: None,
            in_flight: None,
            resumes: 0,
        }
    }

    /// The journal's first entry for this task.
    pub fn start_entry(&self) -> Entry {
        Entry::Start {
            instruction: self.instruction.clone(),
            target: [self.target[0], self.target[1]],
        }
    }

    /// Continues a task from its journal (a restarted executive): the finished stages, the planner's view of
    /// the last one, the goal ids and the task time. The last stage's outcome is only trusted once the world
    /// agrees (the object held or not, as the backend reports it); otherwise it counts as failed and the planner
    /// decides from the scene.
    pub fn resume(&mut self, entries: &[Entry]) -> Resume {
        let ours = entries.iter().any(|e| {
            matches!(e, Entry::Start { instruction, target }
                if *instruction == self.instruction
                    && (target[0] - self.target[0]).abs() < 1e-9
                    && (target[1] - self.target[1]).abs() < 1e-9)
        });
        if !ours {
            return Resume::Fresh;
        }
        let mut stages = 0;
        for e in entries {
            match e {
                Entry::Done { summary } => return Resume::Done(summary.clone()),
                Entry::Resumed { .. } => self.resumes += 1,
                Entry::Begin {
                    record,
                    goals,
                    held,
                    pick_offset,
                    target_z,
                    held_transform,
                } => {
                    if let Some(t) = held_transform {
                        self.held_transform = Some(t.get());
                    }
                    if pick_offset.is_some() {
                        self.pick_offset = *pick_offset;
                    }
                    if let Some(z) =
                        target_z.filter(|z| z.is_finite() && !self.target[2].is_finite())
                    {
                        self.set_target_z(z);
                    }
                    self.in_flight = (!goals.is_empty()).then(|| InFlight {
                        record: record.clone(),
                        goals: goals.iter().map(Goal::from).collect(),
                        held: *held,
                    });
                }
                Entry::Stage {
                    record,
                    succeeded,
                    failures_in_a_row,
                    goal_failures,
                    object_held,
                    next_goal_id,
                    elapsed_s,
                } => {
                    stages += 1;
                    self.records.push(record.clone());
                    self.ctx.previous_keyframe = Some(record.name.clone());
                    self.ctx.previous_finished = true;
                    self.ctx.previous_succeeded = *succeeded;
                    self.ctx.failures_in_a_row = *failures_in_a_row;
                    self.goal_failures = *goal_failures;
                    self.next_goal_id = self.next_goal_id.max(*next_goal_id);
                    self.resume_elapsed_s = Some(*elapsed_s);
                    self.resume_check = Some((*object_held, record.name.clone()));
                    // The stage begun last has finished.
                    self.in_flight = None;
                }
                Entry::Start { .. } => {}
            }
        }
        self.resumes += 1;
        if self.resume_check.is_none() && self.in_flight.is_none() {
            // No stage had finished or begun: nothing to check against the world.
            self.journal_out.push(Entry::Resumed {
                stages: 0,
                after: None,
                world_agrees: true,
                elapsed_s: 0.0,
                adopted: None,
            });
        }
        // Goal ids continue past anything the killed executive may have sent after its last entry.
        self.next_goal_id += 1000;
        let after = self.ctx.previous_keyframe.clone();
        self.say(format!(
            "resumed from the journal: {stages} stage(s) done{}",
            after
                .as_deref()
                .map(|a| format!(", the last {a}"))
                .unwrap_or_default()
        ));
        Resume::Resumed { stages, after }
    }

    /// The first step with control's status after a resume: the stage that was under way is followed to its end when
    /// control still follows one of its goals (control kept it through the kill, and the world is wherever that goal
    /// has taken it: judging the last finished stage against it would misread a lift under way as a failed pick);
    /// otherwise its goals never reached control and the task goes on after the last finished stage.
    fn adopt_in_flight(
        &mut self,
        now_s: f64,
        elapsed_s: f64,
        fl: InFlight,
        status: &ControlStatus,
    ) {
        let name = fl.record.name.clone();
        let n = fl.goals.len();
        let Some(index) = fl.goals.iter().position(|g| g.goal_id == status.goal_id) else {
            self.say(format!(
                "{name} had begun but control follows none of its goals (goal {}): it is decided again",
                status.goal_id
            ));
            if self.resume_check.is_none() {
                self.journal_out.push(Entry::Resumed {
                    stages: self.records.len(),
                    after: None,
                    world_agrees: true,
                    elapsed_s,
                    adopted: None,
                });
            }
            return;
        };
        // The adopted stage is judged by its own rule when it ends, not the finished one by the world now.
        let after = self.resume_check.take().map(|(_, stage)| stage);
        self.say(format!(
            "{name} was under way and control still follows its goal {} of {n}: following it to its end",
            index + 1
        ));
        self.journal_out.push(Entry::Resumed {
            stages: self.records.len(),
            after,
            world_agrees: true,
            elapsed_s,
            adopted: Some(name.clone()),
        });
        self.ctx.previous_keyframe = Some(name);
        self.ctx.previous_finished = false;
        self.records.push(fl.record);
        self.active = Some(Active {
            record: self.records.len() - 1,
            goals: fl.goals,
            index,
            goal_start_s: now_s,
            held: fl.held,
            following_since_s: None,
        });
    }

    fn set_target_z(&mut self, z: f64) {
        self.target[2] = z;
        self.ctx.target_object = self
            .target
            .iter()
            .all(|v| v.is_finite())
            .then_some(self.target);
    }

    /// Journal entries since the last call.
    pub fn take_journal(&mut self) -> Vec<Entry> {
        std::mem::take(&mut self.journal_out)
    }

    pub fn is_done(&self) -> bool {
        self.done_s.is_some()
    }

    /// Human-readable events since the last call (for the operator's console and the planner log).
    pub fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }

    pub fn records(&self) -> &[StageRecord] {
        &self.records
    }

    pub fn context(&self) -> &PlannerContext {
        &self.ctx
    }

    fn say(&mut self, msg: String) {
        self.log.push(msg);
    }

    /// Says where the object's pose comes from whenever that changes: the simulator, motion capture or the head
    /// camera; a perceived pose held while the tags are out of sight (carried close to the camera, occluded); or
    /// none at all.
    fn say_object_view(&mut self, observed: Option<&ObjectState>) {
        use ipc_schemas::object_source;
        let view = observed.map(|o| {
            (
                o.source,
                o.source == object_source::PERCEPTION && o.age_ms > OUT_OF_SIGHT_MS,
            )
        });
        if view == self.object_view {
            return;
        }
        let msg = match (view, observed) {
            (None, _) | (_, None) => "the object is not observed: no pose to plan with".to_string(),
            (Some((object_source::PERCEPTION, true)), Some(o)) => format!(
                "the object is out of the head camera's sight: planning with its last perceived pose ({:.1} s old)",
                f64::from(o.age_ms) / 1000.0
            ),
            (Some((object_source::PERCEPTION, false)), _) => {
                "the object's pose comes from perception (the head camera's AprilTags)".to_string()
            }
            (Some((object_source::MOCAP, _)), _) => {
                "the object's pose comes from motion capture".to_string()
            }
            (Some(_), _) => "the object's pose comes from the simulator's ground truth".to_string(),
        };
        self.object_view = view;
        self.say(msg);
    }

    fn update_context(&mut self, inp: &Inputs) {
        if let Some(s) = inp.state {
            let finite = s.root_pos.iter().chain(&s.root_quat).all(|v| v.is_finite());
            if finite {
                self.ctx.robot_root = Pose2 {
                    x: s.root_pos[0] as f64,
                    y: s.root_pos[1] as f64,
                    yaw: quat_yaw_of(&s.root_quat),
                };
                self.ctx.robot_root_z = s.root_pos[2] as f64;
                self.ctx.robot_root_quat = s.root_quat.map(|v| v as f64);
            }
            let v = (s.base_lin_vel[0] as f64).hypot(s.base_lin_vel[1] as f64);
            if v.is_finite() {
                let dt = self.base_speed_at.map_or(f64::INFINITY, |t| inp.now_s - t);
                let a = (dt / BASE_SPEED_TAU_S).clamp(0.0, 1.0);
                self.base_speed += a * (v - self.base_speed);
                self.base_speed_at = Some(inp.now_s);
            }
        }
        let observed = inp
            .object
            .filter(|o| o.valid != 0 && o.pos.iter().chain(&o.quat).all(|v| v.is_finite()));
        self.say_object_view(observed);
        let Some(o) = observed else {
            // Not observed: no pose to report, and no speed estimate (an old one would block or free the
            // readiness rule on stale data).
            self.ctx.object = None;
            self.ctx.object_to_target_m = None;
            self.last_object = None;
            self.object_speed = 0.0;
            self.settled_since_s = None;
            self.unseen_since_s.get_or_insert(inp.now_s);
            return;
        };
        self.unseen_since_s = None;
        self.search_turns = 0;
        self.stepped_back = false;
        self.search_advanced = false;
        let p = [o.pos[0] as f64, o.pos[1] as f64, o.pos[2] as f64];
        self.last_seen_xy = Some([p[0], p[1]]);
        let jumped = self.ctx.object.is_none_or(|q| {
            ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt()
                > PERCEIVED_JUMP_M
        });
        if jumped || self.settled_since_s.is_none() {
            self.settled_since_s = Some(inp.now_s);
        }
        self.ctx.object = Some([p[0], p[1], p[2], quat_yaw_of(&o.quat)]);
        self.ctx.object_held = o.attached != 0;
        self.object_grasped = o.contacts & ipc_schemas::object_contact::BOTH_HANDS
            == ipc_schemas::object_contact::BOTH_HANDS;
        if o.half_extents.iter().all(|h| h.is_finite() && *h > 0.0) {
            self.object_half = Some(o.half_extents);
        }
        // The resting height, from an object nothing of the robot touches: "not held" alone is also a box in the
        // palms for a moment when a hand's contact flickers during the carry.
        let untouched = o.contacts & ipc_schemas::object_contact::BOTH_HANDS == 0;
        if !self.target[2].is_finite() && o.attached == 0 && untouched {
            self.set_target_z(p[2]);
        }
        let d = ((p[0] - self.target[0]).powi(2) + (p[1] - self.target[1]).powi(2)).sqrt();
        self.ctx.object_to_target_m = Some(d);
        match self.last_object {
            Some((t, last)) => {
                // Speed over at least 0.1 s: per-step differences of a noisy pose would never read "still".
                let dt = inp.now_s - t;
                if dt >= 0.1 {
                    let v = ((p[0] - last[0]).powi(2)
                        + (p[1] - last[1]).powi(2)
                        + (p[2] - last[2]).powi(2))
                    .sqrt()
                        / dt;
                    self.object_speed = v;
                    self.last_object = Some((inp.now_s, p));
                }
            }
            None => self.last_object = Some((inp.now_s, p)),
        }
    }

    /// The readiness rule of the paper: control reports the robot stationary and the object is still.
    /// A robot that is still standing up (or damped) is not following the goal yet.
    fn following(&self, status: &ControlStatus) -> bool {
        matches!(
            ipc_schemas::ControlMode::from_u32(status.mode),
            Some(ipc_schemas::ControlMode::HoldPose | ipc_schemas::ControlMode::Policy)
        )
    }

    /// Whether the object's pose may be planned with: unobserved (nothing to plan with, the look-around decides),
    /// not perceived, or perceived and steady for [`PERCEIVED_SETTLE_S`].
    fn pose_settled(&self, now_s: f64) -> bool {
        self.ctx.object.is_none()
            || self
                .object_view
                .is_none_or(|(src, _)| src != ipc_schemas::object_source::PERCEPTION)
            || self
                .settled_since_s
                .is_some_and(|t| now_s - t >= PERCEIVED_SETTLE_S)
    }

    fn at_rest(&self, status: &ControlStatus) -> bool {
        // A controller still realising its goal (a whole-body stage between two of its phases) is not at rest
        // even when the robot is momentarily still.
        self.following(status)
            && status.stationary != 0
            && status.goal_in_progress == 0
            && self.object_speed < self.cfg.object_still_mps
    }

    /// The held object's offset from the robot where a whole-body controller puts it down (heading frame, m): as
    /// picked, else the stand-off straight ahead.
    fn place_offset(&self, reach: &WholeBodyReach) -> [f64; 2] {
        self.pick_offset.unwrap_or([reach.standoff_m, 0.0])
    }

    /// Whether a carry toward `goal` stands to put the held object down: its heading within
    /// [`CARRY_HEADING_TOL_RAD`] of the goal's, or where a whole-body controller would put the object down within
    /// [`WholeBodyReach::place_tol_m`] of the target (always, without a whole-body controller).
    fn carry_placed_ok(&self, state: &RobotState, goal: &Goal) -> bool {
        let Some(reach) = self.cfg.whole_body else {
            return true;
        };
        let p = self.place_point(&reach, state);
        heading_error(state, goal) <= CARRY_HEADING_TOL_RAD
            || (p[0] - self.target[0]).hypot(p[1] - self.target[1]) <= reach.place_tol_m
    }

    /// Where a whole-body controller would put the held object down with the robot standing as it does, m.
    fn place_point(&self, reach: &WholeBodyReach, state: &RobotState) -> [f64; 2] {
        let [ox, oy] = self.place_offset(reach);
        let [dx, dy] = from_heading_frame(quat_yaw_of(&state.root_quat), ox, oy);
        [state.root_pos[0] as f64 + dx, state.root_pos[1] as f64 + dy]
    }

    fn goal_errors(&self, status: &ControlStatus) -> [f64; 3] {
        [
            status.root_err_m as f64,
            status.joint_rmse_rad as f64,
            status.object_err_m as f64,
        ]
    }

    /// One decision step. Returns a goal to publish when a new goal starts.
    pub fn step(&mut self, inp: &Inputs) -> Option<Goal> {
        if self.done_s.is_some() {
            return None;
        }
        let resumed_at = self.resume_elapsed_s.take();
        let start = *self
            .start_s
            .get_or_insert(inp.now_s - resumed_at.unwrap_or(0.0));
        self.last_now_s = inp.now_s;
        self.update_context(inp);
        if let Some(fl) = self.in_flight.take() {
            match inp.status {
                Some(st) => self.adopt_in_flight(inp.now_s, inp.now_s - start, fl, st),
                None => self.in_flight = Some(fl),
            }
        }
        if self.in_flight.is_none() && inp.object.is_some_and(|o| o.valid != 0) {
            if let Some((held, stage)) = self.resume_check.take() {
                let agrees = held == self.ctx.object_held;
                if !agrees {
                    self.ctx.previous_succeeded = false;
                    self.say(format!(
                        "the journal says the object was {} after {stage}, the backend reports it {}: {stage} \
                         counts as failed",
                        if held { "held" } else { "not held" },
                        if self.ctx.object_held { "held" } else { "not held" },
                    ));
                }
                self.journal_out.push(Entry::Resumed {
                    stages: self.records.len(),
                    after: Some(stage),
                    world_agrees: agrees,
                    elapsed_s: inp.now_s - start,
                    adopted: None,
                });
            }
        }
        if inp.now_s - start > self.cfg.task_timeout_s {
            self.say(format!(
                "task timeout after {:.0} s",
                self.cfg.task_timeout_s
            ));
            self.abandoned = Some("task timeout".into());
            self.done_s = Some(inp.now_s);
            return None;
        }
        let (state, status) = match (inp.state, inp.status) {
            (Some(s), Some(st)) => (s, st),
            _ => return None, // nothing to decide on yet
        };
        if status.mode == ipc_schemas::ControlMode::Damping as u32
            && status.mode_reason == ipc_schemas::mode_reason::FALLEN
        {
            // Control damped a robot that fell; nothing here can stand it up, so no goal is asked for again.
            let note = "the robot fell: control switched to damping";
            if self.active.is_some() {
                self.finish(inp.now_s, false, Some(note.into()), status);
            }
            self.say(format!("{note}; the task ends"));
            self.abandoned = Some("the robot fell".into());
            self.done_s = Some(inp.now_s);
            return None;
        }
        if let Some(act) = self.active.as_mut() {
            // The minimum goal time counts from when the controller follows the goal: a whole-body stage, or the
            // legs rising into the walking policy's stance after one, is not yet the goal being followed.
            if status.goal_in_progress != 0 || act.following_since_s.is_none() {
                act.following_since_s = Some(inp.now_s);
            }
            let followed_s = act.following_since_s.map_or(0.0, |t| inp.now_s - t);
            let goal = act.goals[act.index];
            let held = act.held;
            let is_last = act.index + 1 == act.goals.len();
            let elapsed = inp.now_s - act.goal_start_s;
            if !is_last {
                let d = ((goal.root_pos[0] - state.root_pos[0]).powi(2)
                    + (goal.root_pos[1] - state.root_pos[1]).powi(2))
                .sqrt() as f64;
                if d <= self.cfg.waypoint_tol_m {
                    act.index += 1;
                    act.goal_start_s = inp.now_s;
                    return Some(act.goals[act.index]);
                }
                if elapsed > self.cfg.goal_timeout_s {
                    return self.finish(
                        inp.now_s,
                        false,
                        Some("intermediate goal not reached in time".into()),
                        status,
                    );
                }
                return None;
            }
            // The last goal of the choice: finished when control reports it and everything is still.
            let ours = status.goal_id == goal.goal_id;
            let min_time = followed_s >= self.cfg.min_goal_s && elapsed >= goal.duration_s as f64;
            // A carry ends once the robot is near its goal and slow, without waiting for it to stand still: the
            // loaded walking policy keeps stepping beside a goal it cannot close in on (10 s of side steps in
            // `kino demo` while the box turned further in the palms), and the next keyframe goal makes it stand
            // before the whole-body controller takes over (runtime/control/src/wbc.rs).
            let carry_arrived = held == Some(HeldRule::Carried)
                && self.following(status)
                && status.goal_in_progress == 0
                && self.ctx.object_held
                && self.goal_errors(status)[0]
                    <= self.cfg.whole_body.map_or(0.0, |r| r.carry_tol_m)
                && self.carry_placed_ok(state, &goal)
                && self.base_speed < CARRY_ARRIVED_MPS;
            // The last goal of a walk is reached with its heading too: the robot crouches, grasps and places with its
            // feet where they stand, and an approach that ended 18° off the box made the crouch fall (kino eval).
            // A carry is not held back for its heading: the loaded walk turns slowly and a carry waiting to turn
            // ended at rest outside its position tolerance (kino eval).
            let heading_ok = goal.kind != goal_kind::LOCOMOTION
                || held.is_some()
                || heading_error(state, &goal) <= APPROACH_HEADING_TOL_RAD;
            if ours && min_time && heading_ok && (self.at_rest(status) || carry_arrived) {
                self.carry_arrived = carry_arrived && !self.at_rest(status);
                let e = self.goal_errors(status);
                let carry_tol = self.cfg.whole_body.map_or(0.0, |r| r.carry_tol_m);
                let held_ok = match held {
                    None => e[0] <= self.cfg.root_tol_m,
                    Some(HeldRule::Carried) => {
                        e[0] <= carry_tol
                            && self.ctx.object_held
                            && self.carry_placed_ok(state, &goal)
                    }
                    Some(HeldRule::Grasped) => self.object_grasped,
                    Some(HeldRule::Held) => self.ctx.object_held,
                    Some(HeldRule::Any) => true,
                    Some(HeldRule::Released) => !self.ctx.object_held,
                };
                let fell = self.ctx.robot_root_z < self.cfg.fallen_below_m;
                if fell {
                    return self.finish(
                        inp.now_s,
                        false,
                        Some(format!(
                            "the robot fell (pelvis {:.2} m)",
                            self.ctx.robot_root_z
                        )),
                        status,
                    );
                }
                let ok = held_ok
                    && (e[1] <= self.cfg.joint_tol_rad || status.joint_goal_untracked != 0)
                    && (goal.has_object == 0
                        || (e[2].is_finite() && e[2] <= self.cfg.object_tol_m));
                return self.finish(inp.now_s, ok, None, status);
            }
            if elapsed > self.cfg.goal_timeout_s {
                return self.finish(
                    inp.now_s,
                    false,
                    Some("goal not reached in time".into()),
                    status,
                );
            }
            return None;
        }
        // No goal is active: ask only when everything is at rest (a goal that timed out may have left the robot
        // moving) and not while backing off from a failed request.
        // After a carry that arrived while the robot still stepped, the next keyframe is asked for at once: its
        // goal is what stops the walk (waiting for rest kept the robot stepping toward the carry goal).
        let moving_on = self.carry_arrived && self.ctx.object_held;
        if !(moving_on || self.at_rest(status))
            || inp.now_s < self.retry_after_s
            || !self.pose_settled(inp.now_s)
        {
            return None;
        }
        self.carry_arrived = false;
        // No plan without the object's pose (a perception that has not yet seen it, or lost it for longer than it
        // holds a pose): planning blind sent the robot to where it stood and into a crouch before nothing.
        if self.ctx.object.is_none() && !self.ctx.object_held {
            if !self.looked_for_object && state.root_pos[2] < LOOK_BELOW_ROOT_Z {
                self.looked_for_object = true;
                return self.look_for_object(inp.now_s, state);
            }
            // Standing and still not seeing it (outside the camera's view from where the robot stands): turn to
            // look around, a camera's field at a time.
            let unseen_s = self.unseen_since_s.map_or(0.0, |t| inp.now_s - t);
            if state.root_pos[2] >= LOOK_BELOW_ROOT_Z && unseen_s >= SEARCH_AFTER_S {
                // Lost at the feet (dropped): first out from over it, then around.
                if let Some(from) = self.last_seen_xy.filter(|_| !self.stepped_back) {
                    let d = (state.root_pos[0] as f64 - from[0])
                        .hypot(state.root_pos[1] as f64 - from[1]);
                    if d < LOOK_NEAR_M {
                        self.stepped_back = true;
                        return self.step_back_to_look(inp.now_s, state, from);
                    }
                }
                if self.search_turns < SEARCH_TURNS {
                    return self.turn_to_look(inp.now_s, state);
                }
                if !self.search_advanced {
                    self.search_advanced = true;
                    return self.advance_to_look(inp.now_s, state);
                }
            }
            return None;
        }
        self.looked_for_object = false;
        self.request(inp.now_s, state)
    }

    fn finish(
        &mut self,
        now_s: f64,
        ok: bool,
        note: Option<String>,
        status: &ControlStatus,
    ) -> Option<Goal> {
        let act = self.active.take().expect("active goal");
        let e = self.goal_errors(status);
        let rec = &mut self.records[act.record];
        rec.end_s = Some(now_s - self.start_s.unwrap_or(0.0));
        rec.succeeded = Some(ok);
        rec.root_err_m = e[0].is_finite().then_some(e[0]);
        rec.joint_rmse_rad = e[1].is_finite().then_some(e[1]);
        rec.object_err_m = e[2].is_finite().then_some(e[2]);
        rec.note = note.clone();
        let name = rec.name.clone();
        self.ctx.previous_finished = true;
        self.ctx.previous_succeeded = ok;
        self.ctx.goal_errors = finite_errors(e);
        if ok {
            self.ctx.failures_in_a_row = 0;
        } else {
            self.ctx.failures_in_a_row += 1;
            self.goal_failures += 1;
        }
        self.say(format!(
            "{name}: {} (root {:.3} m, joints {:.3} rad, object {}){}",
            if ok { "reached" } else { "FAILED" },
            e[0],
            e[1],
            if e[2].is_finite() {
                format!("{:.3} m", e[2])
            } else {
                "-".into()
            },
            note.map(|n| format!(" — {n}")).unwrap_or_default()
        ));
        self.journal_out.push(Entry::Stage {
            record: self.records[act.record].clone(),
            succeeded: ok,
            failures_in_a_row: self.ctx.failures_in_a_row,
            goal_failures: self.goal_failures,
            object_held: self.ctx.object_held,
            next_goal_id: self.next_goal_id,
            elapsed_s: now_s - self.start_s.unwrap_or(now_s),
        });
        if self.goal_failures > self.cfg.max_goal_failures {
            self.abandoned = Some(format!("{} failed goals", self.goal_failures));
            self.done_s = Some(now_s);
        }
        None
    }

    fn ask(&mut self) -> Result<(Choice, f64, String), PlannerError> {
        let t0 = std::time::Instant::now();
        let use_fallback = self.using_fallback;
        let res = if use_fallback {
            match self.fallback.as_mut() {
                Some(f) => f.next(&self.instruction, &self.ctx),
                None => Err(PlannerError::Unreachable("no fallback planner".into())),
            }
        } else {
            self.planner.next(&self.instruction, &self.ctx)
        };
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let who = if use_fallback {
            "builtin (fallback)".to_string()
        } else {
            self.planner.name().to_string()
        };
        res.map(|c| (c, ms, who))
    }

    /// A failed or invalid planner answer: keep the current goal, back off, and fall back (or give up) when the
    /// planner keeps failing.
    fn planner_failed(&mut self, now_s: f64, e: PlannerError) -> Option<Goal> {
        self.planner_failures += 1;
        self.planner_failures_total += 1;
        if matches!(e, PlannerError::InvalidReply(_)) {
            self.invalid_replies += 1;
        }
        self.retry_after_s = now_s + self.cfg.planner_retry_s;
        self.say(format!("planner: {e} (keeping the current goal)"));
        if self.planner_failures >= self.cfg.max_planner_failures {
            if !self.using_fallback && self.fallback.is_some() {
                self.using_fallback = true;
                self.planner_failures = 0;
                // The fallback decides at once: the task is not delayed by the back-off of the failed planner.
                self.retry_after_s = f64::NEG_INFINITY;
                self.say(format!(
                    "planner {} failed {} times in a row: FALLING BACK to the built-in planner",
                    self.planner.name(),
                    self.cfg.max_planner_failures
                ));
            } else {
                self.abandoned = Some(format!("planner failed: {e}"));
                self.done_s = Some(now_s);
            }
        }
        None
    }

    fn request(&mut self, now_s: f64, state: &RobotState) -> Option<Goal> {
        let request_started = std::time::Instant::now();
        let (choice, ms, who) = match self.ask() {
            Ok(v) => v,
            Err(e) => return self.planner_failed(now_s, e),
        };
        self.latencies_ms.push(ms);
        self.realize_choice(now_s, state, choice, ms, who, request_started)
    }

    /// The object is lost (not observed, not held) with the robot crouched — after a place that went wrong, its
    /// arms in front of the camera: stand up, once per loss, to look again. The planner then starts over from what
    /// the scene shows.
    fn look_for_object(&mut self, now_s: f64, state: &RobotState) -> Option<Goal> {
        let stand = self
            .library
            .names()
            .find(|n| self.library.get(n).is_some_and(|k| k.has_tag("stand")))?
            .to_string();
        self.say(format!(
            "the object is lost with the robot crouched: {stand}, to look for it"
        ));
        self.planner.reset();
        if let Some(f) = self.fallback.as_mut() {
            f.reset();
        }
        let choice = Choice {
            keyframe: stand,
            object_to_manipulate: false,
            task_complete: false,
        };
        let g = self.realize_choice(
            now_s,
            state,
            choice,
            0.0,
            "executive".into(),
            std::time::Instant::now(),
        );
        // Not a step of the task: the planner resumes from the scene, not after this stand.
        self.ctx.previous_keyframe = None;
        g
    }

    /// The object is not in view of a standing robot: turn in place to the next of [`SEARCH_HEADINGS_DEG`] (a
    /// walking goal at the robot's own position) so the head camera sees another sector. Not a step of the task:
    /// the planner starts again from the scene once the object is seen.
    fn turn_to_look(&mut self, now_s: f64, state: &RobotState) -> Option<Goal> {
        if self.search_turns == 0 {
            self.search_from_yaw = quat_yaw_of(&state.root_quat);
        }
        let heading_deg = SEARCH_HEADINGS_DEG[self.search_turns as usize];
        self.search_turns += 1;
        let msg = format!(
            "the object is not in view: turning to {heading_deg:+.0}° to look for it ({} of {SEARCH_TURNS})",
            self.search_turns
        );
        let yaw = self.search_from_yaw + heading_deg.to_radians();
        self.look_from(now_s, state.root_pos, yaw, "look_around", msg)
    }

    /// A full turn has not found the object: walk [`SEARCH_ADVANCE_M`] ahead along the heading the look-around
    /// started from, facing it, and turn once more from there (the turns start again).
    fn advance_to_look(&mut self, now_s: f64, state: &RobotState) -> Option<Goal> {
        let yaw = self.search_from_yaw;
        let mut pos = state.root_pos;
        pos[0] += (SEARCH_ADVANCE_M * yaw.cos()) as f32;
        pos[1] += (SEARCH_ADVANCE_M * yaw.sin()) as f32;
        self.search_turns = 0;
        let msg = format!(
            "the object is not in view after a full turn: walking {SEARCH_ADVANCE_M:.1} m ahead (where the robot \
             first faced) to look again (the camera sees the floor to about 2 m)"
        );
        self.look_from(now_s, pos, yaw, "look_around", msg)
    }

    /// The object was lost within [`LOOK_NEAR_M`] of a standing robot (last seen at `from`): walk back to
    /// [`STEP_BACK_TO_M`] from there, facing it, so that the head camera sees the floor where it fell. Not a step
    /// of the task, as [`Self::turn_to_look`].
    fn step_back_to_look(
        &mut self,
        now_s: f64,
        state: &RobotState,
        from: [f64; 2],
    ) -> Option<Goal> {
        let (rx, ry) = (state.root_pos[0] as f64, state.root_pos[1] as f64);
        let (dx, dy) = (rx - from[0], ry - from[1]);
        let d = dx.hypot(dy);
        // Straight over it: back along the robot's own heading.
        let away = if d > 0.05 {
            dy.atan2(dx)
        } else {
            quat_yaw_of(&state.root_quat) + std::f64::consts::PI
        };
        let mut pos = state.root_pos;
        pos[0] = (from[0] + STEP_BACK_TO_M * away.cos()) as f32;
        pos[1] = (from[1] + STEP_BACK_TO_M * away.sin()) as f32;
        let msg = format!(
            "the object is not in view and was last seen {d:.2} m from the robot (at its feet): stepping back to \
             {STEP_BACK_TO_M:.1} m from there to look for it"
        );
        self.look_from(
            now_s,
            pos,
            away + std::f64::consts::PI,
            "step_back_to_look",
            msg,
        )
    }

    /// A walking goal to stand at `pos` facing `yaw` and look (the stand keyframe's joints): the look-around's and
    /// the step back's, recorded as `record` and not as a step of the task (the planner starts again from the
    /// scene once the object is seen).
    fn look_from(
        &mut self,
        now_s: f64,
        pos: [f32; 3],
        yaw: f64,
        record: &str,
        msg: String,
    ) -> Option<Goal> {
        let stand = self
            .library
            .names()
            .find(|n| self.library.get(n).is_some_and(|k| k.has_tag("stand")))?
            .to_string();
        let kf = self.library.get(&stand)?.clone();
        self.say(msg);
        self.planner.reset();
        if let Some(f) = self.fallback.as_mut() {
            f.reset();
        }
        let goal = Goal {
            goal_id: self.next_goal_id,
            root_pos: pos,
            root_quat: yaw_quat_f32(yaw),
            q: kf.pose.q.map(|v| v as f32),
            library_index: self.library.index_of(&stand).unwrap_or(u32::MAX as usize) as u32,
            kind: goal_kind::LOCOMOTION,
            duration_s: self.cfg.min_goal_s as f32,
            ..Default::default()
        };
        self.next_goal_id += 1;
        self.records.push(StageRecord {
            name: record.into(),
            start_s: now_s - self.start_s.unwrap_or(now_s),
            end_s: None,
            succeeded: None,
            goals: 1,
            root_err_m: None,
            joint_rmse_rad: None,
            object_err_m: None,
            planner_ms: 0.0,
            planner: "executive".into(),
            note: None,
        });
        self.begin_stage(vec![goal], None, now_s);
        // Not a step of the task (as the stand of `look_for_object`).
        self.ctx.previous_keyframe = None;
        Some(goal)
    }

    /// Starts the stage of the last record: journals its goals with what later stages need (before control can
    /// follow them: the caller publishes the first after this), then follows them.
    fn begin_stage(&mut self, goals: Vec<Goal>, held: Option<HeldRule>, goal_start_s: f64) {
        let record = self.records.len() - 1;
        self.journal_out.push(Entry::Begin {
            record: self.records[record].clone(),
            goals: goals
                .iter()
                .map(crate::journal::JournalGoal::from)
                .collect(),
            held,
            pick_offset: self.pick_offset,
            target_z: self.target[2].is_finite().then_some(self.target[2]),
            held_transform: self
                .held_transform
                .as_ref()
                .map(crate::journal::HeldTransform::of),
        });
        self.active = Some(Active {
            record,
            goals,
            index: 0,
            goal_start_s,
            held,
            following_since_s: None,
        });
    }

    fn realize_choice(
        &mut self,
        now_s: f64,
        state: &RobotState,
        choice: Choice,
        ms: f64,
        who: String,
        request_started: std::time::Instant,
    ) -> Option<Goal> {
        if choice.task_complete {
            self.planner_failures = 0;
            self.complete = true;
            self.say(format!("{who}: task complete"));
            self.done_s = Some(now_s);
            return None;
        }
        let Some(kf) = self.library.get(&choice.keyframe).cloned() else {
            // The gateway validates names against its library; a different library here is still an invalid
            // answer, never a goal.
            let e = PlannerError::InvalidReply(format!(
                "{who} chose {:?}, which is not in the library",
                choice.keyframe
            ));
            return self.planner_failed(now_s, e);
        };
        self.planner_failures = 0;
        let index = self.library.index_of(&kf.name).unwrap_or(u32::MAX as usize) as u32;
        let at_target = kf.has_tag("carry") || kf.has_tag("place") || kf.has_tag("release");
        let here = [state.root_pos[0] as f64, state.root_pos[1] as f64];
        let frame = if at_target {
            // Where the object goes: the target, with the object's own size (as observed, else the keyframe's).
            let z = if self.target[2].is_finite() {
                self.target[2]
            } else {
                kf.object
                    .as_ref()
                    .map(|o| o.half_extents[2])
                    .unwrap_or(0.15)
            };
            let c = [self.target[0], self.target[1], z];
            Some(matched_frame(
                &kf,
                c,
                self.target[3],
                self.half_extents(&kf),
                here,
            ))
        } else if let (true, true, Some((tgt, src_pos, src_quat)), Some(src)) = (
            kf.object_held,
            choice.object_to_manipulate && self.ctx.object_held,
            self.held_transform,
            kf.object.as_ref(),
        ) {
            Some(carried_frame(&tgt, src_pos, src_quat, src))
        } else {
            self.ctx
                .object
                .map(|o| matched_frame(&kf, [o[0], o[1], o[2]], o[3], self.half_extents(&kf), here))
        };
        if let (Some(f), Some(src), true, false) = (
            frame,
            kf.object.as_ref(),
            choice.object_to_manipulate,
            at_target,
        ) {
            if !self.ctx.object_held || self.held_transform.is_none() {
                self.held_transform = Some((f, src.pos, src.quat));
            }
        }
        let current = (state.root_pos, state.root_quat);
        let record = StageRecord {
            name: kf.name.clone(),
            start_s: now_s - self.start_s.unwrap_or(now_s),
            end_s: None,
            succeeded: None,
            goals: 0,
            root_err_m: None,
            joint_rmse_rad: None,
            object_err_m: None,
            planner_ms: ms,
            planner: who.clone(),
            note: None,
        };
        // A whole-body controller computes its own hand targets from the observed object (and the executive places
        // its root, below): the retargeter places only the keyframe's root and keeps its posture.
        let use_object = choice.object_to_manipulate && self.cfg.whole_body.is_none();
        let mut pose = match self.realizer.retarget(&kf, frame, use_object, current) {
            Ok(p) => p,
            Err(e) => return self.realize_failed(now_s, record, e),
        };
        let locomotion = kf.has_tag("approach") || kf.has_tag("carry") || kf.has_tag("locomotion");
        if let Some(reach) = self.cfg.whole_body {
            self.place_for_whole_body(&kf, &reach, state, &mut pose);
        }
        let mut goals = Vec::new();
        let base = Goal {
            root_pos: pose.root_pos,
            root_quat: pose.root_quat,
            q: pose.q,
            object_pos: pose.object_pos,
            object_quat: pose.object_quat,
            has_object: pose.has_object,
            library_index: index,
            kind: goal_kind::KEYFRAME,
            duration_s: match self.cfg.whole_body {
                Some(r) if kf.has_tag("place") => r.place_s as f32,
                _ => self.cfg.min_goal_s as f32,
            },
            ..Default::default()
        };
        if locomotion {
            let start = [
                state.root_pos[0],
                state.root_pos[1],
                quat_yaw_of(&state.root_quat) as f32,
            ];
            let end = [
                pose.root_pos[0],
                pose.root_pos[1],
                quat_yaw_of(&pose.root_quat) as f32,
            ];
            let mut path = match self.realizer.plan(start, end) {
                Ok(p) => p,
                Err(e) => return self.realize_failed(now_s, record, e),
            };
            if let Some(why) = direct_step(start, end, &path) {
                self.say(format!("{}: {why}", kf.name));
                path = vec![end];
            }
            for (i, p) in path.iter().enumerate() {
                let mut g = base;
                g.kind = goal_kind::LOCOMOTION;
                g.root_pos = [p[0], p[1], pose.root_pos[2]];
                g.root_quat = if i + 1 == path.len() {
                    pose.root_quat
                } else {
                    yaw_quat_f32(f64::from(p[2]))
                };
                goals.push(g);
            }
        }
        if goals.is_empty() {
            goals.push(base);
        }
        for g in goals.iter_mut() {
            g.goal_id = self.next_goal_id;
            self.next_goal_id += 1;
        }
        self.say(format!(
            "{who} ({ms:.1} ms): {} (object_to_manipulate: {}) → {} goal(s)",
            kf.name,
            choice.object_to_manipulate,
            goals.len()
        ));
        self.ctx.previous_keyframe = Some(kf.name.clone());
        self.ctx.previous_finished = false;
        let mut record = record;
        record.goals = goals.len();
        self.records.push(record);
        let first = goals[0];
        // The goal starts when it is published, after the planner and the realiser returned: their time does
        // not count towards the goal's minimum time.
        let published_s = now_s + request_started.elapsed().as_secs_f64();
        let held = match self.cfg.whole_body {
            Some(_) if kf.has_tag("pick") => Some(HeldRule::Grasped),
            Some(_) if kf.has_tag("lift") => Some(HeldRule::Held),
            Some(_) if kf.has_tag("place") => Some(HeldRule::Any),
            Some(_) if kf.has_tag("release") => Some(HeldRule::Released),
            Some(_) if kf.has_tag("carry") => Some(HeldRule::Carried),
            _ => None,
        };
        self.begin_stage(goals, held, published_s);
        Some(first)
    }

    /// Places a retargeted keyframe where a whole-body controller that keeps its feet can realise it (see
    /// [`WholeBodyReach`]). Postures and heights stay the keyframe's.
    fn place_for_whole_body(
        &mut self,
        kf: &kino_keyframes::library::Keyframe,
        reach: &WholeBodyReach,
        state: &RobotState,
        pose: &mut ipc_schemas::KeyframePose,
    ) {
        let here = [state.root_pos[0] as f64, state.root_pos[1] as f64];
        let yaw_here = quat_yaw_of(&state.root_quat);
        let object = self.ctx.object;
        let set_root = |pose: &mut ipc_schemas::KeyframePose, xy: [f64; 2], yaw: f64| {
            pose.root_pos[0] = xy[0] as f32;
            pose.root_pos[1] = xy[1] as f32;
            pose.root_quat = yaw_quat_f32(yaw);
        };
        if kf.has_tag("approach") {
            let Some(o) = object else { return };
            // Square to the face nearest the robot: the face normals are the object's yaw plus quarter turns.
            let bearing = (here[1] - o[1]).atan2(here[0] - o[0]);
            let q = std::f64::consts::FRAC_PI_2;
            let n = o[3] + ((bearing - o[3]) / q).round() * q;
            let xy = [
                o[0] + reach.standoff_m * n.cos(),
                o[1] + reach.standoff_m * n.sin(),
            ];
            set_root(pose, xy, n + std::f64::consts::PI);
            pose.has_object = 0;
        } else if kf.has_tag("carry") {
            let t = self.target;
            let dir = (t[1] - here[1]).atan2(t[0] - here[0]);
            // The controller puts the box down where it was picked relative to the feet, not where it carries it
            // (`carry_ahead_m`): the walk ends with that point on the target.
            let [ox, oy] = self.place_offset(reach);
            let [dx, dy] = from_heading_frame(dir, ox, oy);
            let xy = [t[0] - dx, t[1] - dy];
            set_root(pose, xy, dir);
            // Where the held object should arrive: over the target at the height it is carried at.
            if let Some(o) = object {
                pose.object_pos = [t[0] as f32, t[1] as f32, o[2] as f32];
            }
        } else {
            set_root(pose, here, yaw_here);
            if let (true, Some(o)) = (kf.has_tag("pick"), object) {
                pose.object_pos = [o[0] as f32, o[1] as f32, o[2] as f32];
                pose.has_object = 1;
                self.pick_offset = Some(to_heading_frame(yaw_here, o[0] - here[0], o[1] - here[1]));
            } else if let (true, Some(o)) = (kf.has_tag("lift"), object) {
                // Lifted as far as the controller lifts (the keyframe's box is at chest height, 0.52 m up); the
                // controller draws it in to `carry_ahead` ahead of the feet, a few cm from where it was picked.
                let z = o[2] + reach.lift_m.min(reach.max_lift_m);
                pose.has_object = 1;
                pose.object_pos = [o[0] as f32, o[1] as f32, z as f32];
            } else if let (true, Some(o)) = (kf.has_tag("place"), object) {
                // Put down where the controller puts it: the pick's offset from the robot, at resting height.
                let z = if self.target[2].is_finite() {
                    self.target[2]
                } else {
                    o[2]
                };
                let p = self.place_point(reach, state);
                pose.object_pos = [p[0] as f32, p[1] as f32, z as f32];
                pose.has_object = 1;
            }
        }
    }

    /// The object's half extents: as observed, else the keyframe's source object, else a nominal box.
    fn half_extents(&self, kf: &kino_keyframes::library::Keyframe) -> [f32; 3] {
        self.object_half
            .or_else(|| kf.object.as_ref().map(|o| o.half_extents.map(|v| v as f32)))
            .unwrap_or([0.2, 0.15, 0.15])
    }

    fn realize_failed(
        &mut self,
        now_s: f64,
        mut record: StageRecord,
        e: RealizeError,
    ) -> Option<Goal> {
        self.say(format!("{}: {e} (keeping the current goal)", record.name));
        let kf_name = record.name.clone();
        // A retarget or path service that is down would otherwise be asked again at the loop rate.
        self.retry_after_s = now_s + self.cfg.planner_retry_s;
        record.end_s = Some(now_s - self.start_s.unwrap_or(now_s));
        record.succeeded = Some(false);
        record.note = Some(e.to_string());
        self.records.push(record);
        self.ctx.previous_keyframe = Some(kf_name);
        self.ctx.previous_finished = true;
        self.ctx.previous_succeeded = false;
        self.ctx.failures_in_a_row += 1;
        self.goal_failures += 1;
        if self.goal_failures > self.cfg.max_goal_failures {
            self.abandoned = Some(format!("{} failed goals", self.goal_failures));
            self.done_s = Some(now_s);
        }
        None
    }

    /// The outcome so far (final once [`Executive::is_done`]).
    pub fn summary(&self) -> Summary {
        let mut l = self.latencies_ms.clone();
        l.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        let object_error_m = self.ctx.object_to_target_m;
        Summary {
            task_complete: self.complete,
            success: self.complete
                && object_error_m
                    .map(|d| d <= self.cfg.success_radius_m)
                    .unwrap_or(false),
            object_error_m,
            keyframes: self.records.clone(),
            planner_requests: l.len(),
            planner_p50_ms: if l.is_empty() { 0.0 } else { l[l.len() / 2] },
            planner_max_ms: l.last().copied().unwrap_or(0.0),
            invalid_replies: self.invalid_replies,
            planner_failures: self.planner_failures_total,
            fallback_used: self.using_fallback,
            timed_out: self.abandoned.as_deref() == Some("task timeout"),
            abandoned: self.abandoned.clone(),
            duration_s: match self.start_s {
                Some(a) => self.done_s.unwrap_or(self.last_now_s) - a,
                None => 0.0,
            },
            resumes: self.resumes,
        }
    }
}

/// Heading of a box frame: the yaw of whichever of its x / y axes lies closer to the floor plane.
fn box_heading(q: [f64; 4]) -> f64 {
    let x = quat_rotate(&q, &[1.0, 0.0, 0.0]);
    let y = quat_rotate(&q, &[0.0, 1.0, 0.0]);
    if x[0].hypot(x[1]) >= y[0].hypot(y[1]) {
        x[1].atan2(x[0])
    } else {
        y[1].atan2(y[0]) - std::f64::consts::FRAC_PI_2
    }
}

/// The target object frame that corresponds to the keyframe's source frame.
///
/// Perception reports a box on the floor as (centre, yaw) with its own axis convention, while a library frame
/// taken from motion capture may carry any of the box's symmetric orientations (the clip's box frame is upside
/// down). The box-normalised transform needs corresponding frames, so the target keeps the source frame's tilt and
/// differs from it by a rotation about the vertical only. A box is symmetric under half turns (and quarter turns
/// when its footprint is square), so among those equivalent yaws the one that places the robot's root nearest to
/// where it stands now is chosen: the robot does not walk around the object to reach the recorded side.
pub fn matched_frame(
    kf: &kino_keyframes::library::Keyframe,
    centre: [f64; 3],
    yaw: f64,
    half_extents: [f32; 3],
    robot_xy: [f64; 2],
) -> ObjectFrame {
    let Some(src) = kf.object.as_ref() else {
        return ObjectFrame {
            pos: centre.map(|v| v as f32),
            quat: yaw_quat_f32(yaw),
            half_extents,
        };
    };
    let src_heading = box_heading(src.quat);
    let square =
        (half_extents[0] - half_extents[1]).abs() <= 0.05 * half_extents[0].max(half_extents[1]);
    let turns: &[f64] = if square {
        &[0.0, 1.0, 2.0, 3.0]
    } else {
        &[0.0, 2.0]
    };
    let rel = [
        kf.pose.root_pos[0] - src.pos[0],
        kf.pose.root_pos[1] - src.pos[1],
    ];
    let mut best = (f64::INFINITY, 0.0);
    for k in turns {
        let d = yaw + k * std::f64::consts::FRAC_PI_2 - src_heading;
        let (c, s) = (d.cos(), d.sin());
        let root = [
            centre[0] + c * rel[0] - s * rel[1],
            centre[1] + s * rel[0] + c * rel[1],
        ];
        let dist = (root[0] - robot_xy[0]).hypot(root[1] - robot_xy[1]);
        if dist < best.0 {
            best = (dist, d);
        }
    }
    let d = best.1;
    let q = quat_mul(&yaw_quat(d), &src.quat);
    ObjectFrame {
        pos: centre.map(|v| v as f32),
        quat: q.map(|v| v as f32),
        half_extents,
    }
}

/// The frame of a held object for a keyframe recorded with the object at `src`: the planar transform (yaw about
/// the vertical and translation) that took the last whole-body keyframe's library frame (`src_pos`, `src_quat`) to
/// its scene frame `tgt`, applied to `src`.
pub fn carried_frame(
    tgt: &ObjectFrame,
    src_pos: [f64; 3],
    src_quat: [f64; 4],
    src: &kino_keyframes::library::ObjectFrame,
) -> ObjectFrame {
    let d = box_heading(tgt.quat.map(|v| v as f64)) - box_heading(src_quat);
    let (c, s) = (d.cos(), d.sin());
    let rel = [
        src.pos[0] - src_pos[0],
        src.pos[1] - src_pos[1],
        src.pos[2] - src_pos[2],
    ];
    let pos = [
        tgt.pos[0] as f64 + c * rel[0] - s * rel[1],
        tgt.pos[1] as f64 + s * rel[0] + c * rel[1],
        tgt.pos[2] as f64 + rel[2],
    ];
    ObjectFrame {
        pos: pos.map(|v| v as f32),
        quat: quat_mul(&yaw_quat(d), &src.quat).map(|v| v as f32),
        half_extents: tgt.half_extents,
    }
}
