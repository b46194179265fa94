//! Goals for a whole-body controller that keeps its feet (`ExecutiveConfig::whole_body`): where the executive places
//! them and how it judges them — by what the backend measures of the object, and only once control has stopped
//! realising the goal.

mod common;

use common::*;
use ipc_schemas::{goal_kind, object_contact};
use kino_executive::{Executive, ExecutiveConfig, WholeBodyReach};

const TARGET: [f64; 4] = [4.0, 0.0, 0.2, 0.0];

fn executive(first: &'static str, object: bool) -> Executive<FakeRealizer> {
    executive_logged(first, object).0
}

fn executive_logged(
    first: &'static str,
    object: bool,
) -> (
    Executive<FakeRealizer>,
    std::rc::Rc<std::cell::RefCell<RealizerLog>>,
) {
    let cfg = ExecutiveConfig {
        whole_body: Some(WholeBodyReach::default()),
        ..Default::default()
    };
    scripted_executive(cfg, first, object, 3, TARGET)
}

#[test]
fn the_approach_ends_at_the_controllers_standoff_square_to_the_face_nearest_the_robot() {
    let (mut ex, log) = executive_logged("walk_to_box", false);
    let mut w = World::new();
    // The box 2 m ahead, turned 30° about z: its nearest face to the robot has its normal at 30° + 180°.
    let yaw = 30f64.to_radians();
    w.object.quat = [(yaw / 2.0).cos() as f32, 0.0, 0.0, (yaw / 2.0).sin() as f32];
    w.run_until(&mut ex, 0.1, |_| {});
    let first = w
        .goals
        .first()
        .unwrap_or_else(|| panic!("approach goals: {:?}", ex.take_log()));
    assert_eq!(first.kind, goal_kind::LOCOMOTION);
    // The path planner was asked for a path to the stand-off pose.
    let end = log.borrow().plans[0].1;
    let n = yaw + std::f64::consts::PI;
    let reach = WholeBodyReach::default().standoff_m;
    let want = [2.0 + reach * n.cos(), reach * n.sin()];
    let got = [end[0] as f64, end[1] as f64];
    assert!(
        (got[0] - want[0]).hypot(got[1] - want[1]) < 1e-4,
        "stand-off root {got:?}, want {want:?}"
    );
    let facing = end[2] as f64;
    assert!(
        (facing - yaw).abs() < 1e-4,
        "faces the box square to the face: yaw {facing}, want {yaw}"
    );
}

#[test]
fn a_pick_is_judged_by_both_hands_on_the_object_and_not_by_where_the_pelvis_crouched() {
    for (contacts, reached) in [
        (
            object_contact::BOTH_HANDS | object_contact::ENVIRONMENT,
            true,
        ),
        (
            object_contact::LEFT_HAND | object_contact::ENVIRONMENT,
            false,
        ),
    ] {
        let mut ex = executive("crouch_to_pick_box", true);
        let mut w = World::new();
        w.state.root_pos = [1.5, 0.0, 0.75];
        w.run_until(&mut ex, 0.1, |_| {});
        let g = w.goals[0];
        assert_eq!(g.kind, goal_kind::KEYFRAME);
        assert_eq!(
            [g.root_pos[0], g.root_pos[1]],
            [1.5, 0.0],
            "a pick keeps the root where the robot stands"
        );
        assert_eq!(
            g.object_pos, w.object.pos,
            "the hands go to the observed box"
        );
        // The pelvis crouched 0.2 m away from the keyframe's height: reported, not a criterion; the whole-body
        // controller does not track the keyframe's joint angles (control says so).
        w.report(0.2, 0.5, 0.01);
        w.status.joint_goal_untracked = 1;
        w.object.contacts = contacts;
        w.run_until(&mut ex, 3.0, |_| {});
        let r = &ex.records()[0];
        assert_eq!(r.succeeded, Some(reached), "contacts {contacts:#b}: {r:?}");
        assert_eq!(r.root_err_m, Some(0.2_f32 as f64));
    }
}

#[test]
fn the_minimum_goal_time_counts_from_when_control_stops_realising_the_goal() {
    let mut ex = executive("crouch_to_pick_box", true);
    let mut w = World::new();
    w.object.contacts = object_contact::BOTH_HANDS;
    w.report(0.05, 0.1, 0.01);
    w.run_until(&mut ex, 0.1, |_| {});
    assert_eq!(w.goals.len(), 1);
    // Control takes 4 s to realise the pick (hand-over, reach, squeeze) while the robot is stationary throughout.
    w.status.goal_in_progress = 1;
    w.run_until(&mut ex, 4.0, |_| {});
    assert_eq!(
        ex.records()[0].succeeded,
        None,
        "not judged while in progress"
    );
    w.status.goal_in_progress = 0;
    let min = ExecutiveConfig::default().min_goal_s;
    w.run_until(&mut ex, 4.0 + min - 0.1, |_| {});
    assert_eq!(
        ex.records()[0].succeeded,
        None,
        "not judged before the minimum time since it was followed"
    );
    w.run_until(&mut ex, 4.0 + min + 0.2, |_| {});
    assert_eq!(ex.records()[0].succeeded, Some(true));
}

/// A carry asked for with the box held in both hands, the loaded robot stepping at `speed` (never stationary) and
/// control reporting `root_err` from the goal.
fn carrying(speed: f32, root_err: f32) -> (Executive<FakeRealizer>, World) {
    let mut ex = executive("carry_box", true);
    let mut w = World::new();
    w.object.pos = [0.5, 0.0, 0.6];
    w.object.attached = 1;
    w.object.contacts = object_contact::BOTH_HANDS;
    w.status.mode = ipc_schemas::ControlMode::Policy as u32;
    w.run_until(&mut ex, 0.1, |_| {});
    assert!(!w.goals.is_empty(), "carry goals: {:?}", ex.take_log());
    w.status.stationary = 0;
    w.state.base_lin_vel = [speed, 0.0, 0.0];
    w.report(root_err, 0.05, 0.05);
    (ex, w)
}

#[test]
fn the_reach_the_executive_assumes_is_the_whole_body_controllers() {
    let wbc = kino_wbc::WbcConfig::default();
    let r = WholeBodyReach::default();
    assert_eq!(r.carry_ahead_m, wbc.carry_ahead_m);
    assert_eq!(r.max_lift_m, wbc.max_lift_m);
}

#[test]
fn a_carry_near_its_goal_ends_while_the_loaded_robot_still_steps_and_the_next_keyframe_follows_at_once(
) {
    // The loaded walking policy steps on beside a carry goal it cannot close in on: never stationary. Within the
    // carry tolerance and slow, the carry ends and the next keyframe is asked for without waiting for rest (its
    // goal is what stops the walk); outside the tolerance, or still walking fast, it goes on.
    let tol = WholeBodyReach::default().carry_tol_m as f32;
    for (root_err, speed, ends) in [
        (tol - 0.05, 0.05, true),
        (tol + 0.05, 0.05, false),
        (tol - 0.05, 0.3, false),
    ] {
        let (mut ex, mut w) = carrying(speed, root_err);
        // The robot follows the walk's waypoints; the last one is where control reports the root error.
        let follow = |w: &mut World| {
            if let Some(g) = w.goals.last().filter(|g| g.kind == goal_kind::LOCOMOTION) {
                w.state.root_pos[0] = g.root_pos[0];
                w.state.root_pos[1] = g.root_pos[1];
            }
        };
        w.run_until(&mut ex, 1.0, follow);
        let before = w.goals.len();
        w.run_until(&mut ex, 3.0, follow);
        let r = &ex.records()[0];
        if ends {
            assert_eq!(r.succeeded, Some(true), "{r:?}");
            assert!(
                w.goals.len() > before && ex.records().len() >= 2,
                "the next keyframe was asked for while the robot still stepped: {:?}",
                ex.take_log()
            );
        } else {
            assert_eq!(r.succeeded, None, "err {root_err} m at {speed} m/s: {r:?}");
        }
    }
}

#[test]
fn a_carry_whose_speed_only_dips_under_the_arrival_speed_within_a_step_walks_on_until_the_robot_has_slowed(
) {
    // The loaded walk's speed swings within each step (0.07–0.26 m/s in kino demo): one sample under the arrival
    // speed ended a carry still walking at 0.2 m/s, and the lowering that followed fell. The carry ends on the
    // speed over half a second, not on one sample.
    let tol = WholeBodyReach::default().carry_tol_m as f32;
    for (slow, fast, ends) in [(0.05, 0.35, false), (0.03, 0.12, true)] {
        let (mut ex, mut w) = carrying(fast, tol - 0.05);
        let mut n = 0u32;
        let sway = |w: &mut World| {
            if let Some(g) = w.goals.last().filter(|g| g.kind == goal_kind::LOCOMOTION) {
                w.state.root_pos[0] = g.root_pos[0];
                w.state.root_pos[1] = g.root_pos[1];
            }
            n += 1;
            w.state.base_lin_vel[0] = if n.is_multiple_of(4) { slow } else { fast };
        };
        w.run_until(&mut ex, 3.0, sway);
        let r = ex.records()[0].succeeded;
        if ends {
            assert_eq!(r, Some(true), "{:?}", ex.take_log());
        } else {
            assert_eq!(
                r,
                None,
                "a carry swinging between {slow} and {fast} m/s ended: {:?}",
                ex.take_log()
            );
        }
    }
}

#[test]
fn an_approach_that_arrives_off_its_heading_ends_only_once_the_robot_has_turned_to_it() {
    // The box turned 30°: the approach ends facing it at 30°. Arriving at the spot still facing 0°, the robot would
    // crouch 30° off the box with its feet fixed (an 18° error made the crouch fall in kino eval).
    let mut ex = executive("walk_to_box", false);
    let mut w = World::new();
    let yaw = 30f32.to_radians();
    w.object.quat = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
    w.status.mode = ipc_schemas::ControlMode::Policy as u32;
    w.run_until(&mut ex, 0.1, |_| {});
    assert!(!w.goals.is_empty(), "approach goals: {:?}", ex.take_log());
    w.report(0.02, 0.05, f32::NAN);
    // Control follows the waypoints' positions only; the heading stays `facing`.
    let follow = |facing: f32| {
        move |w: &mut World| {
            if let Some(g) = w.goals.last().filter(|g| g.kind == goal_kind::LOCOMOTION) {
                w.state.root_pos[0] = g.root_pos[0];
                w.state.root_pos[1] = g.root_pos[1];
            }
            w.state.root_quat = [(facing / 2.0).cos(), 0.0, 0.0, (facing / 2.0).sin()];
        }
    };
    w.run_until(&mut ex, 3.0, follow(0.0));
    let r = ex.records()[0].succeeded;
    assert_eq!(
        r,
        None,
        "reached at the spot but 30° off: {:?}",
        ex.take_log()
    );
    w.run_until(&mut ex, 5.0, follow(yaw - 5f32.to_radians()));
    let r = ex.records()[0].succeeded;
    assert_eq!(
        r,
        Some(true),
        "turned to within 5° of the box: {:?}",
        ex.take_log()
    );
}

#[test]
fn a_carry_at_its_goal_but_still_turning_walks_on_until_its_heading_would_put_the_box_on_the_target(
) {
    // The controller puts the box down where it was picked relative to the feet, ahead of the robot: at the carry
    // goal's position but still 45° short of its heading the box would land 0.4 m from the target (kino eval trial
    // 21 placed it 0.36–0.40 m off five times over). Turned to within 5°, the carry ends.
    let (mut ex, mut w) = carrying(0.05, 0.03);
    let follow = |facing: f32| {
        move |w: &mut World| {
            if let Some(g) = w.goals.last().filter(|g| g.kind == goal_kind::LOCOMOTION) {
                w.state.root_pos[0] = g.root_pos[0];
                w.state.root_pos[1] = g.root_pos[1];
                let goal_yaw = ipc_schemas::geom::quat_yaw_f32(&g.root_quat);
                let y = goal_yaw + facing;
                w.state.root_quat = [(y / 2.0).cos(), 0.0, 0.0, (y / 2.0).sin()];
            }
        }
    };
    w.run_until(&mut ex, 3.0, follow(45f32.to_radians()));
    let r = ex.records()[0].succeeded;
    assert_eq!(
        r,
        None,
        "at the goal, 45° off its heading: {:?}",
        ex.take_log()
    );
    w.run_until(&mut ex, 5.0, follow(5f32.to_radians()));
    let r = ex.records()[0].succeeded;
    assert_eq!(r, Some(true), "turned to within 5°: {:?}", ex.take_log());
}

/// A stage the scripted planner chose and that succeeded, as a journal records it.
fn finished_stage(name: &str, start_s: f64, end_s: f64) -> kino_executive::StageRecord {
    kino_executive::StageRecord {
        name: name.into(),
        start_s,
        end_s: Some(end_s),
        succeeded: Some(true),
        goals: 1,
        root_err_m: None,
        joint_rmse_rad: None,
        object_err_m: None,
        planner_ms: 0.1,
        planner: "scripted".into(),
        note: None,
    }
}

#[test]
fn a_restarted_executive_carries_the_box_to_where_the_journaled_pick_offset_sets_it_down() {
    use kino_executive::journal::Entry;
    let pick = finished_stage("crouch_to_pick_box", 8.0, 12.0);
    // The box stood 0.55 m ahead and 0.1 m to the left of the pelvis when it was picked (not the stand-off).
    let offset = [0.55, 0.1];
    let journal = [
        Entry::Start {
            instruction: "Put the box on the target.".into(),
            target: [TARGET[0], TARGET[1]],
        },
        Entry::Begin {
            record: pick.clone(),
            goals: Vec::new(),
            held: None,
            pick_offset: Some(offset),
            target_z: None,
            held_transform: None,
        },
        Entry::Stage {
            record: pick,
            succeeded: true,
            failures_in_a_row: 0,
            goal_failures: 0,
            object_held: true,
            next_goal_id: 3,
            elapsed_s: 12.0,
        },
    ];
    let carry_end = |resume: bool| {
        let (mut ex, log) = executive_logged("carry_box", false);
        if resume {
            ex.resume(&journal);
        }
        let mut w = World::new();
        w.object.pos = [0.5, 0.0, 0.6];
        w.object.attached = 1;
        w.object.contacts = object_contact::BOTH_HANDS;
        w.run_until(&mut ex, 0.1, |_| {});
        let plans = &log.borrow().plans;
        assert!(!plans.is_empty(), "carry planned: {:?}", ex.take_log());
        let e = plans[0].1;
        [e[0] as f64, e[1] as f64]
    };
    // Robot at the origin, target straight ahead on x: the feet end the offset short of the target.
    let resumed = carry_end(true);
    let want = [TARGET[0] - offset[0], TARGET[1] - offset[1]];
    assert!(
        (resumed[0] - want[0]).hypot(resumed[1] - want[1]) < 1e-4,
        "carry root {resumed:?}, want {want:?}"
    );
    // Without the journal's offset the executive would assume the stand-off straight ahead.
    let fresh = carry_end(false);
    let standoff = WholeBodyReach::default().standoff_m;
    assert!((fresh[0] - (TARGET[0] - standoff)).abs() < 1e-4 && fresh[1].abs() < 1e-4);
}

/// A journal of a task whose executive had seen the box at rest and begun the carry.
fn journal_after_the_lift(target_z: Option<f64>) -> Vec<kino_executive::journal::Entry> {
    use kino_executive::journal::Entry;
    let lift = finished_stage("lift_box", 12.0, 15.0);
    vec![
        Entry::Start {
            instruction: "Put the box on the target.".into(),
            target: [TARGET[0], TARGET[1]],
        },
        Entry::Begin {
            record: lift.clone(),
            goals: Vec::new(),
            held: None,
            pick_offset: None,
            target_z,
            held_transform: None,
        },
        Entry::Stage {
            record: lift,
            succeeded: true,
            failures_in_a_row: 0,
            goal_failures: 0,
            object_held: true,
            next_goal_id: 3,
            elapsed_s: 15.0,
        },
    ]
}

#[test]
fn a_restarted_executive_that_first_sees_the_box_in_the_hands_puts_it_down_at_its_journaled_resting_height(
) {
    let place_z = |journal: &[kino_executive::journal::Entry]| {
        // The target's height unknown until the box is seen at rest, as `executive --target X,Y` starts.
        let cfg = ExecutiveConfig {
            whole_body: Some(WholeBodyReach::default()),
            ..Default::default()
        };
        let target = [TARGET[0], TARGET[1], f64::NAN, 0.0];
        let (mut ex, log) = scripted_executive(cfg, "place_box", true, 3, target);
        ex.resume(journal);
        let mut w = World::new();
        // In the palms at the carry height, "not held" for a moment (a hand's contact flickered).
        w.object.pos = [0.5, 0.0, 0.6];
        w.object.attached = 0;
        w.object.contacts = object_contact::LEFT_HAND;
        w.run_until(&mut ex, 0.1, |_| {});
        let calls = &log.borrow().retargets;
        let place = calls
            .iter()
            .find(|c| c.keyframe == "place_box")
            .unwrap_or_else(|| panic!("no place: {:?}", ex.take_log()));
        place.target.expect("the place has a target frame").pos[2]
    };
    // It rested 0.25 m up (on a 5 cm mat): not the keyframe's 0.2 m.
    let z = place_z(&journal_after_the_lift(Some(0.25)));
    assert!(
        (z - 0.25).abs() < 1e-6,
        "put down at {z} m, rests at 0.25 m"
    );
    // Without the journaled height it is not taken from the box in the hands either.
    let z = place_z(&journal_after_the_lift(None));
    assert!(z < 0.3, "put down at {z} m: the carried height");
}
