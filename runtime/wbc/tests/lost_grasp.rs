//! A grasp the object has left (it slipped out in a lift) is forgotten on `lose_grasp`: the next keyframe goal with
//! the object is a pick again. Kinematic closed loop, as in `zero_alloc.rs`.

use glam::DVec3;
use kino_robot::Model;
use kino_wbc::controller::{WbcGoal, WbcObject};
use kino_wbc::{KeyframeController, Stage, WbcConfig, WbcInput};

fn run(
    wbc: &mut KeyframeController,
    qpos: &mut [f64; 36],
    goal: &WbcGoal,
    object: &WbcObject,
    ticks: usize,
) {
    let dq = [0.0; 29];
    for _ in 0..ticks {
        wbc.tick(&WbcInput {
            qpos,
            dq: &dq,
            goal: Some(goal),
            object: Some(object),
            dt: 0.002,
        });
        *qpos = *wbc.reference();
    }
}

fn goal(id: u64, z: f64) -> WbcGoal {
    WbcGoal {
        id,
        root_pos: DVec3::new(0.0, 0.0, 0.76),
        q: kino_robot::default_pose(),
        object_pos: DVec3::new(0.52, 0.0, z),
        has_object: true,
        duration_s: 1.0,
    }
}

const BOX: WbcObject = WbcObject {
    pos: DVec3::new(0.52, 0.0, 0.204),
    quat: [1.0, 0.0, 0.0, 0.0],
    half_extents: DVec3::new(0.2355, 0.2295, 0.204),
};

/// A controller that picked the box and is lifting it, and its configuration.
fn lifting() -> (KeyframeController, [f64; 36]) {
    let mut wbc = KeyframeController::new(Model::g1(), WbcConfig::default()).unwrap();
    let mut qpos = [0.0; 36];
    qpos[2] = 0.76;
    qpos[3] = 1.0;
    qpos[7..].copy_from_slice(&kino_robot::default_pose());
    wbc.enter(&qpos, None);
    run(&mut wbc, &mut qpos, &goal(1, 0.204), &BOX, 3000);
    assert!(wbc.status().holding, "the pick ends holding the box");
    run(&mut wbc, &mut qpos, &goal(2, 0.5), &BOX, 500);
    assert_eq!(wbc.status().stage, Stage::MoveObject);
    assert!(wbc.status().holding);
    (wbc, qpos)
}

#[test]
fn after_a_lost_grasp_the_next_goal_with_the_object_is_a_pick_not_a_lift() {
    // Without the loss, a further goal with the object moves the held box (here: lowers it).
    let (mut kept, mut q) = lifting();
    run(&mut kept, &mut q, &goal(3, 0.204), &BOX, 10);
    assert_eq!(kept.status().stage, Stage::MoveObject);
    assert!(kept.status().holding);

    let (mut wbc, mut q) = lifting();
    wbc.lose_grasp();
    assert!(!wbc.status().holding);
    run(&mut wbc, &mut q, &goal(3, 0.204), &BOX, 10);
    assert_eq!(wbc.status().stage, Stage::Pick, "the box is picked again");
    assert!(!wbc.status().holding);
}
