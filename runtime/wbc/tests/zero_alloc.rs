//! The whole-body controller allocates nothing per tick: 15000 ticks through every stage (pick, lift, place,
//! release, posture) with the counting allocator armed. The measured state follows the reference (a kinematic
//! closed loop: no physics needed to exercise every code path of the tick).

#[global_allocator]
static ALLOC: kino_rt::CountingAlloc = kino_rt::CountingAlloc;

use glam::DVec3;
use kino_robot::Model;
use kino_wbc::controller::{WbcGoal, WbcObject};
use kino_wbc::{KeyframeController, Stage, WbcConfig, WbcInput};

#[test]
fn a_whole_body_controller_tick_allocates_nothing_through_every_stage() {
    let mut wbc = KeyframeController::new(Model::g1(), WbcConfig::default()).unwrap();
    let mut qpos = [0.0; 36];
    qpos[2] = 0.76;
    qpos[3] = 1.0;
    qpos[7..].copy_from_slice(&kino_robot::default_pose());
    wbc.enter(&qpos, None);
    let dq = [0.0; 29];
    let object = WbcObject {
        pos: DVec3::new(0.52, 0.0, 0.204),
        quat: [1.0, 0.0, 0.0, 0.0],
        half_extents: DVec3::new(0.2355, 0.2295, 0.204),
    };
    let goal = |id: u64, has: bool, z: f64| WbcGoal {
        id,
        root_pos: DVec3::new(0.0, 0.0, 0.76),
        q: kino_robot::default_pose(),
        object_pos: DVec3::new(0.52, 0.0, z),
        has_object: has,
        duration_s: 1.0,
    };
    let plan = [
        goal(1, true, 0.204),
        goal(2, true, 0.5),
        goal(3, true, 0.204),
        goal(4, false, 0.204),
        goal(5, false, 0.204),
    ];
    let mut seen = Vec::with_capacity(8);
    kino_rt::alloc::arm();
    let before = kino_rt::alloc::armed_allocations();
    for i in 0..15000usize {
        let g = &plan[(i / 3000).min(4)];
        let out = *wbc.tick(&WbcInput {
            qpos: &qpos,
            dq: &dq,
            goal: Some(g),
            object: Some(&object),
            dt: 0.002,
        });
        qpos = *wbc.reference();
        assert!(out.q.iter().chain(out.tau.iter()).all(|v| v.is_finite()));
        if seen.last() != Some(&wbc.status().stage) && seen.len() < seen.capacity() {
            seen.push(wbc.status().stage);
        }
    }
    let allocations = kino_rt::alloc::armed_allocations() - before;
    kino_rt::alloc::disarm();
    assert_eq!(allocations, 0, "allocations in 15000 ticks");
    assert_eq!(
        seen,
        [
            Stage::Pick,
            Stage::MoveObject,
            Stage::Release,
            Stage::Posture
        ],
        "every stage ran"
    );
}
