//! A robot that fell: control damps it (latched, reason `fallen`) and the executive ends the task instead of
//! asking for more goals that nothing can reach from the floor.

mod common;

use common::*;
use ipc_schemas::{mode_reason, ControlMode};
use kino_executive::{Executive, ExecutiveConfig};

/// An executive whose first goal, a walk to the box, is out.
fn walking() -> (Executive<FakeRealizer>, World) {
    let (mut ex, _) = scripted_executive(
        ExecutiveConfig::default(),
        "walk_to_box",
        false,
        1,
        [4.0, 0.0, 0.2, 0.0],
    );
    let mut w = World::new();
    let first = w.run_until(&mut ex, 0.5, |_| {});
    assert_eq!(first.len(), 1, "{:?}", ex.take_log());
    (ex, w)
}

#[test]
fn control_damping_a_fallen_robot_fails_the_goal_and_ends_the_task_with_no_further_goal() {
    let (mut ex, mut w) = walking();
    // Walking, the robot falls; control damps it.
    w.status.stationary = 0;
    w.run_until(&mut ex, 1.0, |_| {});
    w.status.mode = ControlMode::Damping as u32;
    w.status.mode_reason = mode_reason::FALLEN;
    w.state.root_pos[2] = 0.2;
    let after = w.run_until(&mut ex, 30.0, |_| {});
    assert!(after.is_empty(), "{after:?}");
    assert!(ex.is_done());
    let s = ex.summary();
    assert!(!s.success && !s.timed_out);
    assert_eq!(s.abandoned.as_deref(), Some("the robot fell"));
    assert_eq!(s.keyframes.len(), 1);
    assert_eq!(s.keyframes[0].succeeded, Some(false));
    assert!(
        s.keyframes[0]
            .note
            .as_deref()
            .is_some_and(|n| n.contains("damping")),
        "{:?}",
        s.keyframes[0].note
    );
    let log = ex.take_log().join("\n");
    assert!(log.contains("the robot fell"), "{log}");
}

#[test]
fn damping_for_another_reason_does_not_end_the_task() {
    // A stale state or an operator's damping is waited out (the goal times out as before); only a fall ends it.
    let (mut ex, mut w) = walking();
    w.status.mode = ControlMode::Damping as u32;
    w.status.mode_reason = mode_reason::STATE_STALE;
    w.run_until(&mut ex, 3.0, |_| {});
    assert!(!ex.is_done());
}
