//! The executive's decision loop on recorded state sequences: robot state, control status and object state over
//! time fed to `Executive::step`, with scripted planners and a fake realiser.

mod common;

use common::*;
use ipc_schemas::goal_kind;
use kino_executive::{BuiltinPlanner, Executive, ExecutiveConfig, Inputs, Planner, PlannerError};
use kino_keyframes::library::Task;

const TARGET: [f64; 4] = [4.0, 1.0, 0.2, 0.0];

fn executive(
    planner: Box<dyn Planner>,
    fallback: bool,
    waypoints: usize,
) -> Executive<FakeRealizer> {
    let lib = box_library();
    let fb = fallback.then(|| BuiltinPlanner::new(&lib, Task::Box).unwrap());
    let (realizer, _, _) = FakeRealizer::new(waypoints);
    Executive::new(
        ExecutiveConfig::default(),
        lib,
        planner,
        fb,
        realizer,
        "Put the box on the target.",
        TARGET,
    )
}

#[test]
fn nothing_is_asked_before_state_and_control_status_arrive_or_while_control_is_moving() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let mut ex = executive(Box::new(p), false, 1);
    assert!(ex
        .step(&Inputs {
            now_s: 0.0,
            ..Default::default()
        })
        .is_none());
    let mut w = World::new();
    w.status.stationary = 0;
    assert!(w.run_until(&mut ex, 1.0, |_| {}).is_empty());
    assert_eq!(
        log.borrow().contexts.len(),
        0,
        "no request while control is not stationary"
    );
    w.status.stationary = 1;
    let g = w.step(&mut ex).expect("a goal once at rest");
    assert_eq!(log.borrow().contexts.len(), 1);
    assert_eq!(g.goal_id, 1);
}

#[test]
fn nothing_is_asked_while_control_is_still_standing_up_even_if_the_robot_is_still() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let mut ex = executive(Box::new(p), false, 1);
    assert!(ex
        .step(&Inputs {
            now_s: 0.0,
            ..Default::default()
        })
        .is_none());
    let mut w = World::new();
    w.status.mode = ipc_schemas::ControlMode::StandUp as u32;
    assert!(w.run_until(&mut ex, 1.0, |_| {}).is_empty());
    assert_eq!(
        log.borrow().contexts.len(),
        0,
        "no request while control is standing up"
    );
    w.status.mode = ipc_schemas::ControlMode::HoldPose as u32;
    let g = w.step(&mut ex).expect("a goal once at rest");
    assert_eq!(log.borrow().contexts.len(), 1);
    assert_eq!(g.goal_id, 1);
}

#[test]
fn the_next_request_waits_for_the_minimum_time_a_stationary_robot_and_a_still_object_keeping_the_goal_meanwhile(
) {
    let (p, log) = Scripted::new(|i, _| {
        Ok(choice(
            if i == 0 {
                "crouch_to_pick_box"
            } else {
                "lift_box"
            },
            true,
        ))
    });
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.report(0.02, 0.05, 0.03);
    let first = w.step(&mut ex).expect("first goal at rest");
    // Stationary and reached, but the goal's minimum time (1 s) has not passed.
    assert!(w.run_until(&mut ex, 0.9, |_| {}).is_empty());
    // Minimum time passed, but control reports motion (and the object, pushed, starts sliding at 0.2 m/s).
    assert!(w
        .run_until(&mut ex, 2.0, |w| {
            w.status.stationary = 0;
            w.object.pos[0] += (0.2 * DT) as f32;
        })
        .is_empty());
    // Control stationary, but the object is still moving.
    assert!(w
        .run_until(&mut ex, 3.0, |w| {
            w.status.stationary = 1;
            w.object.pos[0] += (0.2 * DT) as f32;
        })
        .is_empty());
    assert_eq!(
        log.borrow().contexts.len(),
        1,
        "no request while anything moves: the current goal is kept"
    );
    assert_eq!(w.status.goal_id, first.goal_id);
    // Everything at rest: the goal finishes and the next request goes out.
    let next = w.run_until(&mut ex, 3.5, |_| {});
    assert_eq!(next.len(), 1);
    assert_eq!(log.borrow().contexts.len(), 2);
    assert!(next[0].goal_id > first.goal_id);
    let rec = &ex.records()[0];
    assert_eq!(rec.succeeded, Some(true));
    assert!(
        rec.end_s.unwrap() >= 3.0,
        "finished only once the object stood still: {:?}",
        rec.end_s
    );
}

#[test]
fn a_goal_control_has_not_picked_up_yet_is_not_finished_by_an_older_status() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.step(&mut ex).unwrap();
    // Control still reports the previous goal (id 0): at rest, but not ours.
    w.run_until(&mut ex, 5.0, |w| w.status.goal_id = 0);
    assert_eq!(log.borrow().contexts.len(), 1);
    assert_eq!(ex.records()[0].succeeded, None);
}

#[test]
fn the_context_carries_the_previous_keyframe_its_outcome_root_object_target_and_goal_errors() {
    let (p, log) = Scripted::new(|i, _| {
        Ok(choice(
            if i == 0 {
                "crouch_to_pick_box"
            } else {
                "lift_box"
            },
            true,
        ))
    });
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.state.root_pos = [1.0, -0.5, 0.74];
    let yaw = 0.3f32;
    w.state.root_quat = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
    w.object.pos = [3.5, 0.8, 0.2];
    w.report(0.04, 0.08, f32::NAN);
    w.step(&mut ex).unwrap();
    {
        let first = &log.borrow().contexts[0];
        assert_eq!(first.previous_keyframe, None);
        assert!(!first.previous_finished);
        assert_eq!(
            first.goal_errors, None,
            "no goal finished before the first request"
        );
        assert!((first.robot_root.x - 1.0).abs() < 1e-6 && (first.robot_root.y + 0.5).abs() < 1e-6);
        assert!((first.robot_root.yaw - 0.3).abs() < 1e-5);
        assert!((first.robot_root_z - 0.74).abs() < 1e-6);
        let o = first.object.unwrap();
        assert!((o[0] - 3.5).abs() < 1e-6 && (o[1] - 0.8).abs() < 1e-6);
        assert_eq!(first.target_object, Some(TARGET));
        let d = first.object_to_target_m.unwrap();
        assert!((d - (0.25f64 + 0.04).sqrt()).abs() < 1e-5, "{d}");
    }
    w.run_until(&mut ex, 2.0, |_| {});
    let ctxs = &log.borrow().contexts;
    assert_eq!(ctxs.len(), 2);
    let second = &ctxs[1];
    assert_eq!(
        second.previous_keyframe.as_deref(),
        Some("crouch_to_pick_box")
    );
    assert!(second.previous_finished && second.previous_succeeded);
    let e = second.goal_errors.unwrap();
    assert!((e.root_m - 0.04).abs() < 1e-6 && (e.joint_rmse_rad - 0.08).abs() < 1e-6);
    assert_eq!(
        e.object_m, None,
        "a non-finite object error is absent, not NaN"
    );
    // The context travels as JSON: every number must survive the trip.
    let json = serde_json::to_string(second).unwrap();
    assert_eq!(
        &serde_json::from_str::<kino_executive::PlannerContext>(&json).unwrap(),
        second
    );
}

#[test]
fn without_a_given_height_the_target_takes_the_height_the_object_rests_at() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let lib = box_library();
    let (realizer, _, _) = FakeRealizer::new(1);
    let mut ex = Executive::new(
        ExecutiveConfig::default(),
        lib,
        Box::new(p),
        None,
        realizer,
        "i",
        [4.0, 1.0, f64::NAN, 0.0],
    );
    let mut w = World::new();
    w.object.pos[2] = 0.23;
    w.step(&mut ex).unwrap();
    let t = log.borrow().contexts[0].target_object.unwrap();
    assert!((t[2] - 0.23).abs() < 1e-6, "{t:?}");
}

#[test]
fn a_failed_goal_is_reported_and_a_planner_that_resends_it_gets_a_fresh_goal_id() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.report(0.5, 0.4, 0.6); // far outside the tolerances
    let first = w.step(&mut ex).unwrap();
    let again = w.run_until(&mut ex, 1.5, |_| {});
    assert_eq!(again.len(), 1, "the failed keyframe is sent again");
    assert!(again[0].goal_id > first.goal_id);
    let ctx = &log.borrow().contexts[1];
    assert!(ctx.previous_finished && !ctx.previous_succeeded);
    assert_eq!(ctx.failures_in_a_row, 1);
    assert_eq!(ex.records()[0].succeeded, Some(false));
    assert!(ex.take_log().iter().any(|l| l.contains("FAILED")));
}

#[test]
fn a_goal_never_reached_times_out_as_a_failure() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let lib = box_library();
    let (realizer, _, _) = FakeRealizer::new(1);
    let cfg = ExecutiveConfig {
        goal_timeout_s: 3.0,
        ..Default::default()
    };
    let mut ex = Executive::new(cfg, lib, Box::new(p), None, realizer, "i", TARGET);
    let mut w = World::new();
    w.step(&mut ex).unwrap();
    // Control keeps moving: never stationary.
    w.run_until(&mut ex, 3.5, |w| w.status.stationary = 0);
    let rec = &ex.records()[0];
    assert_eq!(rec.succeeded, Some(false));
    assert_eq!(rec.note.as_deref(), Some("goal not reached in time"));
    // The robot still moves: the retry waits for rest.
    assert_eq!(log.borrow().contexts.len(), 1);
    w.run_until(&mut ex, 4.0, |w| w.status.stationary = 1);
    assert_eq!(log.borrow().contexts.len(), 2);
}

#[test]
fn the_builtin_planner_retries_a_failed_stage_twice_then_recovers_by_approaching_again() {
    let lib = box_library();
    let builtin = BuiltinPlanner::new(&lib, Task::Box).unwrap();
    let (realizer, rlog, _) = FakeRealizer::new(1);
    let mut ex = Executive::new(
        ExecutiveConfig::default(),
        lib,
        Box::new(builtin),
        None,
        realizer,
        "Move the box.",
        TARGET,
    );
    let mut w = World::new();
    w.report(0.02, 0.02, 0.02);
    w.run_until(&mut ex, 1.5, |_| {}); // walk_to_box reached
    w.report(0.5, 0.5, 0.5); // every pick fails
    w.run_until(&mut ex, 9.0, |_| {});
    let names: Vec<String> = rlog
        .borrow()
        .retargets
        .iter()
        .map(|c| c.keyframe.clone())
        .collect();
    assert_eq!(
        &names[..5],
        [
            "walk_to_box",
            "crouch_to_pick_box",
            "crouch_to_pick_box",
            "crouch_to_pick_box",
            "walk_to_box"
        ],
        "{names:?}"
    );
    // Only the pick is realised relative to the object.
    let calls = rlog.borrow();
    assert!(!calls.retargets[0].use_object && calls.retargets[1].use_object);
}

#[test]
fn the_builtin_planner_walks_the_task_and_completes_when_the_object_rests_at_the_target() {
    let lib = box_library();
    let builtin = BuiltinPlanner::new(&lib, Task::Box).unwrap();
    let (realizer, rlog, _) = FakeRealizer::new(1);
    let mut ex = Executive::new(
        ExecutiveConfig::default(),
        lib,
        Box::new(builtin),
        None,
        realizer,
        "Move the box.",
        TARGET,
    );
    let mut w = World::new();
    w.report(0.02, 0.02, 0.02);
    // The object follows the robot once lifted and is left at the target after the release.
    w.run_until(&mut ex, 30.0, |w| {
        let current = w.goals.last().map(|g| g.library_index);
        match current {
            Some(2..=4) => {
                w.object.attached = 1;
                w.object.pos = [TARGET[0] as f32, TARGET[1] as f32, 0.2];
            }
            Some(5 | 6) => w.object.attached = 0,
            _ => {}
        }
    });
    assert!(ex.is_done());
    let s = ex.summary();
    assert!(s.task_complete && s.success, "{s:?}");
    let names: Vec<String> = rlog
        .borrow()
        .retargets
        .iter()
        .map(|c| c.keyframe.clone())
        .collect();
    let expected: Vec<String> = BOX_STAGES.iter().map(|s| s.0.to_string()).collect();
    assert_eq!(names, expected);
    // Placing is realised at the target, not at the observed object.
    let place = &rlog.borrow().retargets[4];
    let t = place.target.unwrap();
    assert_eq!((t.pos[0], t.pos[1]), (4.0, 1.0));
}

#[test]
fn the_builtin_planner_resumes_from_the_context_a_previous_planner_left() {
    let lib = box_library();
    let mut b = BuiltinPlanner::new(&lib, Task::Box).unwrap();
    let ctx = kino_executive::PlannerContext {
        previous_keyframe: Some("lift_box".into()),
        previous_finished: true,
        previous_succeeded: true,
        object_held: true,
        ..Default::default()
    };
    assert_eq!(b.next("i", &ctx).unwrap().keyframe, "carry_box");
    b.reset();
    let held = kino_executive::PlannerContext {
        object_held: true,
        ..Default::default()
    };
    assert_eq!(
        b.next("i", &held).unwrap().keyframe,
        "carry_box",
        "held with no history: carry"
    );
    b.reset();
    let placed = kino_executive::PlannerContext {
        object_to_target_m: Some(0.1),
        ..Default::default()
    };
    assert_eq!(b.next("i", &placed).unwrap().keyframe, "stand");
}

#[test]
fn a_planner_that_keeps_failing_is_replaced_by_the_builtin_fallback_and_the_log_says_so() {
    let (p, log) =
        Scripted::new(|_, _| Err(PlannerError::Unreachable("connection refused".into())));
    let mut ex = executive(Box::new(p), true, 1);
    let mut w = World::new();
    let goals = w.run_until(&mut ex, 1.0, |_| {});
    assert!(goals.is_empty());
    assert_eq!(
        log.borrow().contexts.len(),
        1,
        "a failed request backs off instead of asking at the loop rate"
    );
    let goals = w.run_until(&mut ex, 2.5, |_| {});
    assert_eq!(log.borrow().contexts.len(), 3, "three failures in a row");
    assert_eq!(goals.len(), 1, "the fallback answers at once");
    assert_eq!(
        goals[0].library_index, 0,
        "the builtin task graph starts with walk_to_box"
    );
    let lines = ex.take_log();
    assert!(
        lines.iter().any(|l| l.contains("FALLING BACK")),
        "{lines:?}"
    );
    let s = ex.summary();
    assert!(s.fallback_used);
    assert_eq!(ex.records()[0].planner, "builtin (fallback)");
    // The failing planner is not asked again.
    w.run_until(&mut ex, 6.0, |_| {});
    assert_eq!(log.borrow().contexts.len(), 3);
}

#[test]
fn answers_outside_the_library_count_as_invalid_replies_and_lead_to_the_fallback() {
    let (p, _) = Scripted::new(|_, _| Ok(choice("fly_to_the_moon", false)));
    let mut ex = executive(Box::new(p), true, 1);
    let mut w = World::new();
    let goals = w.run_until(&mut ex, 3.0, |_| {});
    let s = ex.summary();
    assert_eq!(s.invalid_replies, 3);
    assert!(s.fallback_used);
    assert!(
        goals.iter().all(|g| g.library_index == 0),
        "only the fallback's choice became a goal"
    );
    assert!(ex
        .take_log()
        .iter()
        .any(|l| l.contains("not in the library")));
}

#[test]
fn without_a_fallback_a_planner_that_keeps_failing_ends_the_task() {
    let (p, _) = Scripted::new(|_, _| Err(PlannerError::InvalidReply("prose".into())));
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.run_until(&mut ex, 10.0, |_| {});
    assert!(ex.is_done());
    let s = ex.summary();
    assert!(!s.task_complete);
    assert!(s.abandoned.unwrap().contains("planner failed"));
}

#[test]
fn the_task_times_out_when_the_robot_never_comes_to_rest() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let lib = box_library();
    let (realizer, _, _) = FakeRealizer::new(1);
    let cfg = ExecutiveConfig {
        task_timeout_s: 5.0,
        ..Default::default()
    };
    let mut ex = Executive::new(cfg, lib, Box::new(p), None, realizer, "i", TARGET);
    let mut w = World::new();
    w.status.stationary = 0;
    w.run_until(&mut ex, 20.0, |_| {});
    assert!(ex.is_done());
    assert!(w.t < 5.2, "stopped at the timeout, t = {}", w.t);
    let s = ex.summary();
    assert!(s.timed_out && !s.task_complete);
    assert!((s.duration_s - 5.0).abs() < 0.05, "{}", s.duration_s);
    assert_eq!(log.borrow().contexts.len(), 0);
    assert!(ex.take_log().iter().any(|l| l.contains("task timeout")));
}

#[test]
fn task_complete_stops_the_loop_and_nothing_more_is_asked_or_sent() {
    let (p, log) = Scripted::new(|i, _| {
        Ok(if i == 0 {
            choice("release_box", true)
        } else {
            kino_executive::Choice {
                task_complete: true,
                ..choice("stand", false)
            }
        })
    });
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.object.pos = [4.1, 1.1, 0.2]; // within 0.3 m of the target
    w.report(0.02, 0.02, 0.02);
    w.run_until(&mut ex, 3.0, |_| {});
    assert!(ex.is_done());
    assert_eq!(log.borrow().contexts.len(), 2);
    assert_eq!(w.goals.len(), 1, "the completing answer sends no goal");
    for _ in 0..50 {
        assert!(w.step(&mut ex).is_none());
    }
    assert_eq!(log.borrow().contexts.len(), 2);
    let s = ex.summary();
    assert!(s.task_complete && s.success);
    assert!((s.object_error_m.unwrap() - 0.02f64.sqrt()).abs() < 1e-5);
}

#[test]
fn a_locomotion_keyframe_becomes_path_goals_that_advance_within_the_waypoint_tolerance() {
    let (p, _) = Scripted::new(|_, _| Ok(choice("walk_to_box", false)));
    let mut ex = executive(Box::new(p), false, 3);
    let mut w = World::new();
    let first = w.step(&mut ex).unwrap();
    assert_eq!(first.kind, goal_kind::LOCOMOTION);
    // The fake realiser puts the root 0.5 m before the object at x = 2: waypoints at x = 0.5, 1.0, 1.5.
    assert!(
        (first.root_pos[0] - 0.5).abs() < 1e-5,
        "{:?}",
        first.root_pos
    );
    assert!(
        w.run_until(&mut ex, 0.5, |_| {}).is_empty(),
        "far from the waypoint: keep it"
    );
    w.state.root_pos[0] = 0.4; // within 0.25 m
    let second = w.step(&mut ex).expect("the next waypoint");
    assert_eq!(second.goal_id, first.goal_id + 1);
    assert!((second.root_pos[0] - 1.0).abs() < 1e-5);
    w.state.root_pos[0] = 0.9;
    let last = w.step(&mut ex).expect("the last waypoint");
    assert!((last.root_pos[0] - 1.5).abs() < 1e-5);
    assert_eq!(ex.records()[0].goals, 3);
}

#[test]
fn a_realiser_failure_keeps_the_current_goal_and_counts_as_a_failed_stage() {
    let (p, log) = Scripted::new(|_, _| Ok(choice("crouch_to_pick_box", true)));
    let lib = box_library();
    let (realizer, _, fail) = FakeRealizer::new(1);
    *fail.borrow_mut() = true;
    let mut ex = Executive::new(
        ExecutiveConfig::default(),
        lib,
        Box::new(p),
        None,
        realizer,
        "i",
        TARGET,
    );
    let mut w = World::new();
    assert!(w.run_until(&mut ex, 0.5, |_| {}).is_empty());
    assert_eq!(
        log.borrow().contexts.len(),
        1,
        "a failed realisation backs off before asking again"
    );
    assert_eq!(ex.records()[0].succeeded, Some(false));
    assert!(ex.records()[0]
        .note
        .as_deref()
        .unwrap()
        .contains("IK did not converge"));
    *fail.borrow_mut() = false;
    let goals = w.run_until(&mut ex, 1.5, |_| {});
    assert_eq!(goals.len(), 1);
    let ctx = &log.borrow().contexts[1];
    assert_eq!(ctx.previous_keyframe.as_deref(), Some("crouch_to_pick_box"));
    assert!(ctx.previous_finished && !ctx.previous_succeeded);
}

#[test]
fn the_executive_says_when_the_object_pose_comes_from_perception_when_it_is_out_of_sight_and_when_it_is_lost(
) {
    let (p, _) = Scripted::new(|_, _| Ok(choice("approach_box", false)));
    let mut ex = executive(Box::new(p), false, 1);
    let mut w = World::new();
    w.object.source = ipc_schemas::object_source::PERCEPTION;
    w.object.age_ms = 40;
    w.run_until(&mut ex, 0.5, |_| {});
    w.run_until(&mut ex, 1.0, |w| w.object.age_ms += 20);
    w.run_until(&mut ex, 1.5, |w| w.object.valid = 0);
    let log = ex.take_log();
    let says = |needle: &str| log.iter().filter(|l| l.contains(needle)).count();
    assert_eq!(says("comes from perception"), 1, "{log:#?}");
    assert_eq!(says("out of the head camera's sight"), 1, "{log:#?}");
    assert_eq!(says("not observed"), 1, "{log:#?}");
}
