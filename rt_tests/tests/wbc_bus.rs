//! The whole-body keyframe controller in the `control` process, driving MuJoCo physics in the `sim` process over
//! the bus, lockstep: keyframe goals (pick, lift, place, release, stand) published as the executive would publish
//! them; the box's pose is read from the backend's object state (MuJoCo's free joint), never from a goal.

use std::time::{Duration, Instant};

use ipc_schemas::{goal_kind, source, ControlStatus, Goal, Header, ObjectState, RobotState};
use rt_tests::unique_root;

const BOX_Z: f32 = 0.204;

fn goal(id: u64, has_object: bool, object_z: f32, duration_s: f32) -> Goal {
    let mut q = [0.0f32; 29];
    for (o, d) in q.iter_mut().zip(kino_robot_default().iter()) {
        *o = *d;
    }
    Goal {
        header: Header::now(id, source::EXECUTIVE),
        goal_id: id,
        root_pos: [0.0, 0.0, 0.76],
        root_quat: [1.0, 0.0, 0.0, 0.0],
        q,
        object_pos: [0.52, 0.0, object_z],
        object_quat: [1.0, 0.0, 0.0, 0.0],
        has_object: has_object as u8,
        library_index: u32::MAX,
        kind: goal_kind::KEYFRAME,
        duration_s,
        ..Default::default()
    }
}

/// The G1's knees-bent default pose (SDK order) from the project's joint table.
fn kino_robot_default() -> [f32; 29] {
    kino_robot::default_pose().map(|v| v as f32)
}

#[test]
fn the_control_process_picks_up_the_box_in_mujoco_with_the_whole_body_controller() {
    let root = unique_root("wbc");
    let _procs = rt_tests::spawn_task_physics(&root, "0.52,0,0.204,0", &[]);

    let bus = kino_bus::Bus::new(&root, "test", source::EXECUTIVE).unwrap();
    let mut goals = bus.publisher::<Goal>().unwrap();
    let mut state = bus.subscriber::<RobotState>().unwrap();
    let mut object = bus.subscriber::<ObjectState>().unwrap();
    let mut status = bus.subscriber::<ControlStatus>().unwrap();

    // Simulated seconds at which each goal is sent, from the first state with the whole-body controller active.
    let plan = [
        (0.0, goal(1, true, BOX_Z, 4.5)),
        (6.0, goal(2, true, BOX_Z + 0.4, 2.5)),
        (9.5, goal(3, true, BOX_Z, 2.5)),
        (13.0, goal(4, false, BOX_Z, 2.5)),
        (16.5, goal(5, false, BOX_Z, 2.0)),
    ];
    let end_s = 19.0;
    let deadline = Instant::now() + Duration::from_secs(300);
    let (mut t0, mut next) = (None::<f64>, 0usize);
    let (mut lift_max, mut pelvis_min, mut last_obj) = (0.0f32, f32::MAX, None::<ObjectState>);
    let mut wbc_active = false;
    while Instant::now() < deadline {
        let _ = status.next();
        let _ = object.next();
        let Ok(Some(s)) = state.next() else {
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        let t = s.tick as f64 * 0.002;
        if !wbc_active {
            wbc_active = status
                .latest()
                .is_some_and(|st| st.mode == ipc_schemas::ControlMode::Policy as u32);
            if !wbc_active {
                continue;
            }
        }
        let t0 = *t0.get_or_insert(t);
        while next < plan.len() && t - t0 >= plan[next].0 {
            goals.publish(&plan[next].1).unwrap();
            next += 1;
        }
        pelvis_min = pelvis_min.min(s.root_pos[2]);
        if let Some(o) = object.latest() {
            lift_max = lift_max.max(o.pos[2] - BOX_Z);
            last_obj = Some(*o);
        }
        if t - t0 > end_s {
            break;
        }
    }
    assert!(
        wbc_active,
        "the whole-body controller took the slot after the stand-up"
    );
    assert_eq!(next, plan.len(), "every goal was sent before the deadline");
    let o = last_obj.expect("object state on the bus");
    eprintln!(
        "lift_max {lift_max:.3} m, pelvis_min {pelvis_min:.3} m, box at {:?}",
        o.pos
    );
    assert!(
        lift_max >= 0.10,
        "the box left the floor by ≥ 0.1 m: {lift_max}"
    );
    assert!(pelvis_min > 0.30, "never fell: pelvis ≥ {pelvis_min}");
    let moved = ((o.pos[0] - 0.52).powi(2) + o.pos[1].powi(2)).sqrt();
    assert!(
        moved < 0.3 && o.pos[2] < 0.26,
        "box back on the floor: {:?}",
        o.pos
    );
    let st = status.latest().expect("control status");
    assert_eq!(st.loop_allocations, 0, "no allocation in the loop");
}
