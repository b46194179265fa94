//! An object the runtime does not observe (a perception that has not seen it yet, or has lost it): no keyframe is
//! planned without its pose; a robot left crouched stands up, once, to look for it.

mod common;

use common::*;
use kino_executive::{Executive, ExecutiveConfig};

const TARGET: [f64; 4] = [4.0, 0.0, 0.2, 0.0];

fn executive(first: &'static str) -> Executive<FakeRealizer> {
    scripted_executive(ExecutiveConfig::default(), first, false, 1, TARGET).0
}

#[test]
fn no_keyframe_is_planned_before_the_object_is_observed_and_the_first_comes_once_it_is() {
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    w.object.valid = 0;
    let goals = w.run_until(&mut ex, 2.0, |_| {});
    assert!(goals.is_empty(), "planned blind: {goals:?}");
    let log = ex.take_log().join("\n");
    assert!(log.contains("not observed"), "{log}");
    w.object.valid = 1;
    let goals = w.run_until(&mut ex, 2.2, |_| {});
    assert!(!goals.is_empty(), "{:?}", ex.take_log());
}

#[test]
fn a_lost_object_makes_a_crouched_robot_stand_up_once_to_look_for_it_and_a_standing_one_wait() {
    // Standing (root 0.75 m): the object unseen, the robot waits.
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    w.object.valid = 0;
    assert!(w.run_until(&mut ex, 1.0, |_| {}).is_empty());

    // Crouched (root 0.45 m): one stand goal, from the library's stand keyframe, and no other.
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    w.object.valid = 0;
    w.state.root_pos[2] = 0.45;
    let goals = w.run_until(&mut ex, 0.2, |_| {});
    assert_eq!(goals.len(), 1, "{:?}", ex.take_log());
    let log = ex.take_log().join("\n");
    assert!(log.contains("stand, to look for it"), "{log}");
    // Control reports the stand reached; the object still unseen and the root still low: no second look.
    w.report(0.01, 0.01, f32::NAN);
    let more = w.run_until(&mut ex, 3.0, |_| {});
    assert!(more.is_empty(), "{more:?} {:?}", ex.take_log());
    // Seen again, the planner is asked.
    w.object.valid = 1;
    let goals = w.run_until(&mut ex, 3.5, |_| {});
    assert!(!goals.is_empty(), "{:?}", ex.take_log());
}

#[test]
fn a_standing_robot_that_does_not_see_the_object_looks_left_then_right_a_camera_field_at_a_time_then_plans_once_it_does(
) {
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    w.object.valid = 0;
    // The first detection may take a moment: nothing for the first 3 s.
    assert!(w.run_until(&mut ex, 2.9, |_| {}).is_empty());
    let goals = w.run_until(&mut ex, 3.2, |_| {});
    assert_eq!(goals.len(), 1, "{:?}", ex.take_log());
    let turn = goals[0];
    assert_eq!(turn.kind, ipc_schemas::goal_kind::LOCOMOTION);
    // Where it stands, turned 50° to the left first.
    assert_eq!(turn.root_pos, w.state.root_pos);
    let yaw = 2.0 * f64::from(turn.root_quat[3]).atan2(f64::from(turn.root_quat[0]));
    assert!((yaw.to_degrees() - 50.0).abs() < 1e-3, "turn {yaw} rad");
    assert!(ex
        .take_log()
        .iter()
        .any(|l| l.contains("turning to +50° to look for it (1 of 7)")));
    // Turned (control reports it reached, the robot faces the new heading): the next turn, to the right of where
    // it started.
    w.state.root_quat = turn.root_quat;
    w.report(0.01, 0.01, f32::NAN);
    let more = w.run_until(&mut ex, 5.0, |_| {});
    assert_eq!(more.len(), 1, "{:?}", ex.take_log());
    let yaw2 = 2.0 * f64::from(more[0].root_quat[3]).atan2(f64::from(more[0].root_quat[0]));
    assert!(
        (yaw2.to_degrees() + 50.0).abs() < 1e-3,
        "second turn {yaw2} rad"
    );
    // Seen during the second turn: once it ends, the planner is asked (no third turn).
    w.object.valid = 1;
    w.state.root_quat = more[0].root_quat;
    let next = w.run_until(&mut ex, 7.0, |_| {});
    assert!(!next.is_empty(), "{:?}", ex.take_log());
    assert!(
        next.iter()
            .all(|g| (g.root_pos[0] - w.state.root_pos[0]).abs() > 1e-3),
        "a walk to the box, not a turn: {next:?}"
    );
}

#[test]
fn after_a_full_turn_the_robot_walks_a_metre_ahead_turns_once_more_and_then_stops_looking() {
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    w.object.valid = 0;
    w.report(0.01, 0.01, f32::NAN);
    let goals = w.run_until(&mut ex, 120.0, |w| {
        // Control takes the robot to each goal at once.
        if let Some(g) = w.goals.last() {
            w.state.root_quat = g.root_quat;
            w.state.root_pos = g.root_pos;
        }
    });
    assert_eq!(goals.len(), 15, "{:?}", ex.take_log());
    // Seven turns where it stood, one metre ahead along the heading it started with (facing it), seven turns there.
    assert!(goals[..7].iter().all(|g| g.root_pos == [0.0, 0.0, 0.75]));
    let ahead = goals[7];
    assert!(
        (ahead.root_pos[0] - 1.0).abs() < 1e-5 && ahead.root_pos[1].abs() < 1e-5,
        "{:?}",
        ahead.root_pos
    );
    let yaw = 2.0 * f64::from(ahead.root_quat[3]).atan2(f64::from(ahead.root_quat[0]));
    assert!(
        ipc_schemas::geom::angle_diff(yaw, 0.0).abs() < 1e-3,
        "yaw {yaw}"
    );
    assert!(goals[8..].iter().all(|g| g.root_pos == ahead.root_pos));
    let second = 2.0 * f64::from(goals[8].root_quat[3]).atan2(f64::from(goals[8].root_quat[0]));
    assert!((second.to_degrees() - 50.0).abs() < 1e-3, "{second}");
    assert!(ex
        .take_log()
        .iter()
        .any(|l| l.contains("walking 1.0 m ahead")));
    assert!(
        !ex.is_done(),
        "it waits (the task timeout ends it), never plans blind"
    );
}

#[test]
fn an_object_lost_at_the_feet_makes_the_robot_step_back_from_it_facing_it_once_then_look_around() {
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    // Seen 0.5 m ahead (a box that slipped out of the hands), then lost: under the camera's view.
    // (Seen while the robot still moves: nothing is planned yet.)
    w.object.pos = [0.5, 0.0, 0.2];
    w.status.stationary = 0;
    assert!(w.run_until(&mut ex, 0.5, |_| {}).is_empty());
    w.status.stationary = 1;
    w.object.valid = 0;
    w.report(0.01, 0.01, f32::NAN);
    let before = w.goals.len();
    w.run_until(&mut ex, 4.0, |_| {});
    let back = &w.goals[before..];
    assert_eq!(back.len(), 1, "{back:?} {:?}", ex.take_log());
    let back = back[0];
    assert_eq!(back.kind, ipc_schemas::goal_kind::LOCOMOTION);
    // 1.1 m from where it was seen, on the robot's side of it, facing it.
    assert!(
        (back.root_pos[0] - (0.5 - 1.1)).abs() < 1e-4 && back.root_pos[1].abs() < 1e-4,
        "{:?}",
        back.root_pos
    );
    let yaw = 2.0 * f64::from(back.root_quat[3]).atan2(f64::from(back.root_quat[0]));
    assert!(
        ipc_schemas::geom::angle_diff(yaw, 0.0).abs() < 1e-3,
        "yaw {yaw}"
    );
    let log = ex.take_log().join("\n");
    assert!(log.contains("stepping back to 1.1 m"), "{log}");
    // There and still not seeing it: the turns follow, no second step back.
    w.state.root_pos = back.root_pos;
    w.report(0.01, 0.01, f32::NAN);
    let n = w.goals.len();
    w.run_until(&mut ex, 8.0, |_| {});
    let next = &w.goals[n..];
    assert_eq!(next.len(), 1, "{next:?} {:?}", ex.take_log());
    assert_eq!(next[0].root_pos, back.root_pos, "a turn where it stands");
    assert!(ex
        .take_log()
        .iter()
        .any(|l| l.contains("turning to +50° to look for it (1 of 7)")));
}

#[test]
fn an_object_lost_far_from_the_robot_is_looked_for_by_turning_without_a_step_back() {
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    // Seen 2 m ahead while the robot still moves, then lost.
    w.status.stationary = 0;
    assert!(w.run_until(&mut ex, 0.5, |_| {}).is_empty());
    w.status.stationary = 1;
    w.object.valid = 0;
    w.report(0.01, 0.01, f32::NAN);
    let n = w.goals.len();
    w.run_until(&mut ex, 4.0, |_| {});
    let next = &w.goals[n..];
    assert!(!next.is_empty(), "{:?}", ex.take_log());
    assert_eq!(next[0].root_pos, w.state.root_pos, "a turn where it stands");
    assert!(!ex.take_log().iter().any(|l| l.contains("stepping back")));
}

#[test]
fn a_perceived_pose_is_planned_with_once_it_has_held_without_a_jump_for_a_second() {
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    w.object.source = ipc_schemas::object_source::PERCEPTION;
    // A first sight that is the wrong solution (0.4 m off), replaced by the right one at 0.5 s: nothing is planned
    // on the first, and the plan comes a second after the jump.
    w.object.pos = [2.0, 0.4, 0.2];
    assert!(w.run_until(&mut ex, 0.5, |_| {}).is_empty());
    w.object.pos = [2.0, 0.0, 0.2];
    assert!(
        w.run_until(&mut ex, 1.45, |_| {}).is_empty(),
        "{:?}",
        ex.take_log()
    );
    let goals = w.run_until(&mut ex, 1.7, |_| {});
    assert!(!goals.is_empty(), "{:?}", ex.take_log());

    // The simulator's truth is planned with at once.
    let mut ex = executive("walk_to_box");
    let mut w = World::new();
    assert!(!w.run_until(&mut ex, 0.1, |_| {}).is_empty());
}
