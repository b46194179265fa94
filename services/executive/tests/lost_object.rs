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
