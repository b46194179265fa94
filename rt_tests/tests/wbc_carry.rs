//! Loco-manipulation over the bus: `sim` (MuJoCo task scene, lockstep) and `control --wbc --policy` (the holosoma
//! 29-DoF walking policy for locomotion goals, the whole-body keyframe controller for keyframe goals). The test
//! scripts what the executive sends: walk to the stand-off pose in front of the box, pick and lift it, walk
//! forward carrying it, place it, let go and stand. Everything measured comes from the bus (RobotState,
//! ObjectState — MuJoCo's free joint — and ControlStatus).
//!
//! Measured 2026-12-17 (lockstep, so the figures repeat to a few mm): the walk to the stand-off pose (2.6 cm
//! off), the hand-over (with a keyframe goal the walking policy stands: both feet down, base still), the pick
//! (the whole-body controller with its ankle strategy), the lift to a nearly straight stance (box ≈ 0.35 m up),
//! the hand-over back to the policy (a 1 s blend of the leg targets; the whole-body controller keeps waist and
//! arms, the policy sees them at its default pose and walks at 0.4 × its speed limits), the carry (≈ 0.95 m at
//! 0.2–0.45 m/s, the box ≥ 0.34 m off the floor), the brake (with a keyframe goal while carrying, the policy holds
//! the pose where the goal found it, with damping, until a double support hands over), the place, the release
//! and the stand-up.
//! The second test runs the same script with `sim --sensing robot`: the robot state carries only what the G1
//! measures (a MEMS IMU with noise and bias, noisy encoders) and the estimator's root pose, velocity and
//! contacts; MuJoCo's truth (the ground-truth topic) checks the estimate (pelvis within 4.4 cm all run) and that
//! the robot never fell.
//! Re-measured with the damped carry (walking with the object toward a path goal, the pursuit command is the
//! error minus 1.0 × the velocity): carried 1.25 m, the box put down 0.17 m from the target (it was ≈ 0.45 m past
//! it when the robot braked only once the place goal arrived).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use ipc_schemas::{goal_kind, source, ControlStatus, Goal, Header, ObjectState, RobotState};
use rt_tests::unique_root;

const BOX_Z: f32 = 0.204;
/// The box, and the stand-off pose facing it (pelvis 0.52 m behind its centre: the reach the controller is
/// measured for). The robot starts 1.48 m behind the stand-off pose.
const BOX_X: f32 = 2.0;
const STANDOFF_X: f32 = BOX_X - 0.52;
/// The carry: 1 m forward.
const CARRY_M: f32 = 1.0;

/// The G1's knees-bent default pose (SDK order) from the project's joint table.
fn default_pose() -> [f32; 29] {
    kino_robot::default_pose().map(|v| v as f32)
}

/// A goal at pelvis `(x, 0)` facing +x. A keyframe goal's root is where the robot stands, so that the walking
/// policy, which sees it until the whole-body controller takes over, stands still.
fn goal(id: u64, kind: u32, x: f32, has_object: bool, object: [f32; 3], duration_s: f32) -> Goal {
    Goal {
        header: Header::now(id, source::EXECUTIVE),
        goal_id: id,
        root_pos: [x, 0.0, 0.76],
        root_quat: [1.0, 0.0, 0.0, 0.0],
        q: default_pose(),
        object_pos: object,
        object_quat: [1.0, 0.0, 0.0, 0.0],
        has_object: has_object as u8,
        library_index: u32::MAX,
        kind,
        duration_s,
        ..Default::default()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Approach,
    Pick,
    Lift,
    Carry,
    Place,
    Release,
    Stand,
    Done,
}

#[test]
fn the_control_process_walks_to_the_box_picks_it_up_carries_it_puts_it_on_the_floor_and_stands_up()
{
    carry_script(false);
}

#[test]
fn the_same_task_succeeds_on_the_estimators_root_state_from_the_imu_and_encoders_alone() {
    carry_script(true);
}

/// The script; with `robot_sensing` the robot state carries only what the G1 measures (noisy IMU and encoders)
/// and the estimator's root state, and MuJoCo's truth (ground-truth topic) checks both the estimate and that the
/// robot did not fall.
/// The box's tilt from upright, degrees.
fn box_tilt_deg(o: &ObjectState) -> f32 {
    let q = o.quat;
    (1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

fn carry_script(robot_sensing: bool) {
    let root = unique_root(if robot_sensing {
        "wbc_carry_est"
    } else {
        "wbc_carry"
    });
    let ws = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let holosoma = PathBuf::from(
        std::env::var("KINO_HOLOSOMA_DIR").expect("KINO_HOLOSOMA_DIR (source .cache/env.sh)"),
    );
    let onnx = holosoma.join("models/loco/g1_29dof/fastsac_g1_29dof.onnx");
    assert!(onnx.is_file(), "holosoma policy at {}", onnx.display());
    let sim_args: &[&str] = if robot_sensing {
        &["--sensing", "robot"]
    } else {
        &[]
    };
    let _procs = rt_tests::spawn_task_physics_with(
        &root,
        &format!("{BOX_X},0,{BOX_Z},0"),
        sim_args,
        &[
            "--policy".into(),
            onnx.into_os_string(),
            "--policy-contract".into(),
            format!("{ws}/weights/holosoma_g1_29dof_loco.json").into(),
        ],
    );

    let bus = kino_bus::Bus::new(&root, "test", source::EXECUTIVE).unwrap();
    let mut goals = bus.publisher::<Goal>().unwrap();
    let mut state = bus.subscriber::<RobotState>().unwrap();
    let mut object = bus.subscriber::<ObjectState>().unwrap();
    let mut status = bus.subscriber::<ControlStatus>().unwrap();
    let mut truth = bus
        .pubsub_service_for::<RobotState>(ipc_schemas::Topic::GroundTruth)
        .unwrap()
        .subscriber()
        .unwrap();
    // The estimate against the truth of the same physics step, and the truth's lowest and last pelvis height.
    let (mut est_err_max, mut compared) = (0.0f32, 0u64);
    let (mut truth_pelvis_min, mut truth_pelvis_end) = (f32::MAX, 0.0f32);
    let mut last_truth = None::<RobotState>;

    let carry_x = STANDOFF_X + CARRY_M;
    // The executive's figures for the whole-body controller: the carry's root tolerance (the loaded walking
    // policy stops short of its goal and sways sideways; a script that insisted on 8 cm kept the robot stepping
    // sideways with the box for up to 20 s, and once it dropped it).
    let reach = kino_executive::WholeBodyReach::default();
    let deadline = Instant::now() + Duration::from_secs(540);
    let mut phase = Phase::Approach;
    let mut phase_t = None::<f64>;
    // A phase's time counts from when control reports following its goal (goals reach the loop through control's
    // relay thread, later on a loaded machine), as the executive counts a goal's minimum time.
    let mut pending = None::<u64>;
    let mut t_policy = None::<f64>;
    let mut id = 0u64;
    let mut pelvis_min = f32::MAX;
    let mut pelvis_min_carry = f32::MAX;
    let mut lift_max = 0.0f32;
    let mut carry_min_z = f32::MAX;
    let mut pelvis_at_pick = [0.0f32; 3];
    let mut box_at_lift = [0.0f32; 3];
    let mut box_before_place = [0.0f32; 3];
    let mut last_obj = None::<ObjectState>;
    let mut last_pelvis_z = 0.0f32;
    let mut s_flags_last = 0u32;
    let mut last_t = 0.0;
    let mut report_t = 0.0;
    let (mut box_at_stand, mut pelvis_at_stand) = ([0.0f32; 3], 0.0f32);
    // Approach and hand-over figures: pelvis error at the stand-off pose, lowest pelvis until the pick goal, and
    // the longest run of ticks with both feet down and the base slower than 0.05 m/s after the pick goal.
    let (mut approach_err, mut pelvis_min_walk) = (f32::NAN, f32::MAX);
    let (mut still_run, mut still_best) = (0u64, 0u64);
    // Counted in simulation ticks (this script may see only every few states when the machine is loaded).
    let mut still_tick = None::<u64>;
    while Instant::now() < deadline && phase != Phase::Done {
        let _ = status.next();
        let _ = object.next();
        while let Ok(Some(t)) = truth.next() {
            last_truth = Some(t);
        }
        let Ok(Some(s)) = state.next() else {
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        if let Some(t) = last_truth.filter(|t| t.tick == s.tick && t_policy.is_some()) {
            let d = (0..3)
                .map(|i| (s.root_pos[i] - t.root_pos[i]).powi(2))
                .sum::<f32>()
                .sqrt();
            est_err_max = est_err_max.max(d);
            compared += 1;
            truth_pelvis_min = truth_pelvis_min.min(t.root_pos[2]);
            truth_pelvis_end = t.root_pos[2];
        }
        let t = s.tick as f64 * 0.002;
        last_t = t;
        if t_policy.is_none() {
            if status
                .latest()
                .is_some_and(|st| st.mode == ipc_schemas::ControlMode::Policy as u32)
            {
                t_policy = Some(t);
                id += 1;
                goals
                    .publish(&goal(
                        id,
                        goal_kind::LOCOMOTION,
                        STANDOFF_X,
                        false,
                        [0.0; 3],
                        0.0,
                    ))
                    .unwrap();
                phase_t = Some(t);
            }
            continue;
        }
        let Some(o) = object.latest().copied() else {
            continue;
        };
        last_obj = Some(o);
        last_pelvis_z = s.root_pos[2];
        s_flags_last = s.flags;
        pelvis_min = pelvis_min.min(s.root_pos[2]);
        if let (Some(id), Some(st)) = (pending, status.latest()) {
            if st.goal_id == id {
                pending = None;
                phase_t = Some(t);
            }
        }
        let since = t - phase_t.unwrap_or(t);
        let speed = (s.base_lin_vel[0].powi(2) + s.base_lin_vel[1].powi(2)).sqrt();
        let fine = std::env::var_os("KINO_TRACE").is_some() && matches!(phase, Phase::Place);
        if t - report_t > if fine { 0.2 } else { 1.0 } {
            report_t = t;
            let tilt = box_tilt_deg(&o);
            eprintln!(
                "t {t:6.2} {phase:?} pelvis [{:.3} {:.3} {:.3}] v {speed:.2} feet {:?} box [{:.3} {:.3} {:.3}] tilt {tilt:.1}",
                s.root_pos[0], s.root_pos[1], s.root_pos[2], s.foot_contact, o.pos[0], o.pos[1], o.pos[2]
            );
        }
        let mut next = |p: Phase, g: Goal, phase: &mut Phase| {
            goals.publish(&g).unwrap();
            *phase = p;
            pending = Some(g.goal_id);
            phase_t = None;
            eprintln!("t {t:6.2} -> {p:?} (goal {})", g.goal_id);
        };
        if phase == Phase::Approach {
            pelvis_min_walk = pelvis_min_walk.min(s.root_pos[2]);
        }
        if phase == Phase::Pick && since < 2.0 {
            // Physically still: with robot-like sensing, by the truth of this step (the estimate's raw velocity
            // is noisier than the 0.05 m/s here; the switch itself low-passes it).
            let j = match last_truth.filter(|t| robot_sensing && t.tick == s.tick) {
                Some(t) => t,
                None => s,
            };
            let speed = (j.base_lin_vel[0].powi(2) + j.base_lin_vel[1].powi(2)).sqrt();
            if j.foot_contact == [1, 1] && speed < 0.05 {
                still_run += still_tick.map_or(1, |t0: u64| s.tick.saturating_sub(t0).max(1));
                still_tick = Some(s.tick);
                still_best = still_best.max(still_run);
            } else {
                still_run = 0;
                still_tick = None;
            }
        }
        if phase == Phase::Carry {
            pelvis_min_carry = pelvis_min_carry.min(s.root_pos[2]);
        }
        match phase {
            Phase::Approach => {
                let err = (s.root_pos[0] - STANDOFF_X).hypot(s.root_pos[1]);
                if (err < 0.07 && speed < 0.05 && since > 8.0) || since > 25.0 {
                    pelvis_at_pick = s.root_pos;
                    approach_err = err;
                    id += 1;
                    let g = goal(id, goal_kind::KEYFRAME, s.root_pos[0], true, o.pos, 4.5);
                    next(Phase::Pick, g, &mut phase);
                }
            }
            Phase::Pick if since > 8.0 => {
                id += 1;
                let z = o.pos[2] + 0.4;
                let g = goal(
                    id,
                    goal_kind::KEYFRAME,
                    pelvis_at_pick[0],
                    true,
                    [o.pos[0], o.pos[1], z],
                    2.5,
                );
                next(Phase::Lift, g, &mut phase);
            }
            Phase::Lift if since > 4.0 => {
                box_at_lift = o.pos;
                id += 1;
                let g = goal(id, goal_kind::LOCOMOTION, carry_x, true, o.pos, 0.0);
                next(Phase::Carry, g, &mut phase);
            }
            Phase::Carry => {
                carry_min_z = carry_min_z.min(o.pos[2] - BOX_Z);
                let err = (s.root_pos[0] - carry_x).hypot(s.root_pos[1]);
                if (err < reach.carry_tol_m as f32 && since > 3.0) || since > 20.0 {
                    box_before_place = o.pos;
                    id += 1;
                    let p = [o.pos[0], o.pos[1], BOX_Z];
                    let g = goal(id, goal_kind::KEYFRAME, s.root_pos[0], true, p, 2.5);
                    next(Phase::Place, g, &mut phase);
                }
            }
            Phase::Place if since > 6.0 => {
                id += 1;
                let g = goal(id, goal_kind::KEYFRAME, s.root_pos[0], false, o.pos, 2.5);
                next(Phase::Release, g, &mut phase);
            }
            Phase::Release if since > 3.5 => {
                box_at_stand = o.pos;
                pelvis_at_stand = s.root_pos[2];
                id += 1;
                let g = goal(id, goal_kind::KEYFRAME, s.root_pos[0], false, o.pos, 2.0);
                next(Phase::Stand, g, &mut phase);
            }
            Phase::Stand if since > 3.0 => phase = Phase::Done,
            _ => {}
        }
        if phase == Phase::Lift || phase == Phase::Pick {
            lift_max = lift_max.max(o.pos[2] - BOX_Z);
        }
    }
    let o = last_obj.expect("object state on the bus");
    let carried = o.pos[0] - box_at_lift[0];
    let final_err = (o.pos[0] - (BOX_X + CARRY_M)).hypot(o.pos[1]);
    eprintln!(
        "t_end {last_t:.1} phase {phase:?} lift_max {lift_max:.3} m, carry min height {carry_min_z:.3} m, \
         box at lift {box_at_lift:?}, before place {box_before_place:?}, final {:?} (carried {carried:.3} m, \
         error to target {final_err:.3} m), pelvis_min {pelvis_min:.3} m",
        o.pos
    );
    eprintln!(
        "approach: pelvis {approach_err:.3} m from the stand-off pose, lowest {pelvis_min_walk:.3} m; \
         hand-over: {still_best} ticks still on both feet in the 2 s after the pick goal"
    );
    assert!(
        t_policy.is_some(),
        "the walking policy took the slot after the stand-up"
    );
    assert!(
        phase != Phase::Approach,
        "the robot reached the stand-off pose before the deadline"
    );
    assert!(
        approach_err < 0.08,
        "walked to within 8 cm of the stand-off pose: {approach_err}"
    );
    assert!(
        pelvis_min_walk > 0.6,
        "did not fall walking: pelvis ≥ {pelvis_min_walk}"
    );
    // The switch needs 250 ticks (0.5 s) still on both feet; it gets them only because a keyframe goal makes the
    // walking policy stand (runtime/control/src/wbc.rs). With robot-like sensing the switch judges the estimate
    // (low-passed) while this counts the truth's raw velocity, so the two runs need not coincide: 0.3 s of
    // physical stillness (measured: 263 and 191 ticks in two runs; the pick goal lands at a different phase of the
    // gait from run to run, as the script publishes it when it polls).
    let need = if robot_sensing { 150 } else { 250 };
    assert!(
        still_best >= need,
        "stood still on both feet for the hand-over: {still_best} ticks"
    );
    assert!(lift_max >= 0.1, "lifted the box ≥ 0.1 m: {lift_max}");
    let carried = box_before_place[0] - box_at_lift[0];
    assert!(
        carried >= 0.5 && carry_min_z >= 0.1,
        "carried the box ≥ 0.5 m ({carried}) held ≥ 0.1 m off the floor all the way ({carry_min_z})"
    );
    assert!(
        pelvis_min_carry > 0.6,
        "did not fall while carrying: pelvis ≥ {pelvis_min_carry}"
    );
    assert_eq!(phase, Phase::Done, "the script ran to its end");
    assert!(
        o.pos[2] - BOX_Z < 0.05,
        "the box was put down on the floor: centre {:.3} m, {:.3} m when it stood there",
        o.pos[2],
        BOX_Z
    );
    // Let go: at the release the box stands on its far bottom edge, leaning on the shins (its far end went down
    // first); as the robot stands up it settles flat where it was let go. So: no hand touches it at the end, it
    // moved no more than that settling while the robot stood up, and it stands upright.
    let moved = (o.pos[0] - box_at_stand[0]).hypot(o.pos[1] - box_at_stand[1]);
    let pelvis_end = last_pelvis_z;
    let tilt = box_tilt_deg(&o);
    assert!(
        o.contacts & ipc_schemas::object_contact::BOTH_HANDS == 0,
        "the hands let go: contacts {:#b} at the end",
        o.contacts
    );
    assert!(
        moved < 0.05 && pelvis_end - pelvis_at_stand > 0.15,
        "the box stayed where it was let go ({moved:.3} m) while the robot stood up ({pelvis_at_stand:.3} → \
         {pelvis_end:.3} m)"
    );
    assert!(tilt < 5.0, "the box stands upright: tilt {tilt:.1}°");
    assert!(
        pelvis_end > 0.7,
        "stands at the end: pelvis {pelvis_end:.3} m"
    );
    // The script walks in the frame of the robot's state; with robot-like sensing that is the estimate's, which
    // drifts from the world's (the box's pose is the simulator's truth): the box lands 0.08–0.18 m from the
    // target by the truth (9 runs), 0.01–0.02 m with the true state.
    let bound = if robot_sensing { 0.2 } else { 0.1 };
    assert!(
        final_err < bound,
        "the box stands within {bound} m of the place target: {final_err:.3} m"
    );
    if robot_sensing {
        eprintln!(
            "estimate vs truth: {compared} states compared, pelvis position error ≤ {est_err_max:.3} m; truth: \
             pelvis lowest {truth_pelvis_min:.3} m, last {truth_pelvis_end:.3} m"
        );
        assert!(
            compared > 5000,
            "the truth was on its topic: {compared} states"
        );
        assert!(
            est_err_max < 0.1,
            "the estimated pelvis stayed within 0.1 m of the truth: {est_err_max:.3} m"
        );
        assert!(
            truth_pelvis_min > 0.3 && truth_pelvis_end > 0.7,
            "by the truth, the robot never fell and stands at the end: lowest {truth_pelvis_min:.3}, last \
             {truth_pelvis_end:.3}"
        );
        assert_ne!(
            s_flags_last & ipc_schemas::state_flags::ESTIMATED,
            0,
            "the state is flagged as estimated"
        );
    }
    let st = status.latest().expect("control status");
    assert_eq!(st.loop_allocations, 0, "no allocation in the loop");
}
