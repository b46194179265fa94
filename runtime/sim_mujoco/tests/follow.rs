//! Walk to a pose 3 m away: the path planner's goals, the velocity follower's (vx, vy, wz) commands, the
//! released walking policy and MuJoCo physics, lockstep. Success as in the paper's sim-to-sim: within 0.3 m.
mod common;
use common::*;
use kino_path_planner::{plan, Limits, Pose2};
use kino_policy::{LoadOptions, Policy};
use kino_sim_mujoco::plant::quat_yaw;
use kino_sim_mujoco::walk::{WalkMonitor, Walker};
use kino_sim_mujoco::{
    scenes_dir, FollowerConfig, MujocoPlant, PlantOptions, RobotConfig, SceneSpec, VelocityFollower,
};

fn policy() -> Policy {
    let meta = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../weights/unitree_g1_walking.json"
    );
    Policy::load_with_contract(
        policy_dir().join("g1_motion_lstm.onnx"),
        meta,
        LoadOptions::default(),
    )
    .unwrap()
}

fn walk_to(mut w: Walker, target: Pose2) -> (f64, bool, usize) {
    let (p, q) = w.plant().root_pose();
    let start = Pose2 {
        x: p[0],
        y: p[1],
        yaw: quat_yaw(&q),
    };
    let planned = plan(&start, &target, &Limits::default()).unwrap();
    let goals: Vec<[f64; 3]> = planned
        .goals
        .as_slice()
        .iter()
        .map(|g| [g.x, g.y, g.yaw])
        .collect();
    assert!(!goals.is_empty());
    let mut f = VelocityFollower::new(
        FollowerConfig::default(),
        &goals,
        [start.x, start.y, start.yaw],
    );
    let mut mon = WalkMonitor::new(w.plant());
    let decimation = 10;
    let max_ticks = (30.0 / w.plant().timestep()) as usize;
    let mut arrived_at = None;
    for t in 0..max_ticks {
        // A new velocity command at the policy rate, from the ground-truth root pose.
        if t % decimation == 0 {
            let (p, q) = w.plant().root_pose();
            let pose = [p[0], p[1], quat_yaw(&q)];
            w.velocity_command = f.command(pose);
            if arrived_at.is_none() && f.arrived(pose) {
                arrived_at = Some(t);
            }
        }
        w.tick();
        mon.update(w.plant());
        // Stand 2 s after arriving (the policy steps in place), then judge.
        if arrived_at.is_some_and(|a| t > a + 1000) {
            break;
        }
    }
    let (p, _) = w.plant().root_pose();
    (
        (p[0] - target.x).hypot(p[1] - target.y),
        mon.fell(),
        goals.len(),
    )
}

#[test]
fn the_12dof_g1_walks_to_a_pose_3_m_away_through_the_planner_and_ends_within_0_3_m() {
    let plant = MujocoPlant::load(
        &SceneSpec::file(scene_12dof()),
        RobotConfig::default(),
        PlantOptions::default(),
    )
    .unwrap();
    let target = Pose2 {
        x: 2.4,
        y: 1.8,
        yaw: 0.6,
    };
    let (err, fell, n) = walk_to(Walker::new(plant, policy()).unwrap(), target);
    println!("12-DoF: {n} goals, final error {err:.3} m");
    assert!(!fell);
    assert!(err <= 0.3, "ended {err:.3} m from the target");
}

#[test]
fn the_29dof_g1_walks_to_a_pose_3_m_away_in_the_project_scene_and_ends_within_0_3_m() {
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot_29dof());
    let plant = MujocoPlant::load(
        &scene,
        RobotConfig::default().with_stiff_waist(),
        PlantOptions::default(),
    )
    .unwrap();
    let target = Pose2 {
        x: 3.0,
        y: 0.0,
        yaw: 0.0,
    };
    let (err, fell, n) = walk_to(Walker::new(plant, policy()).unwrap(), target);
    println!("29-DoF: {n} goals, final error {err:.3} m");
    assert!(!fell);
    assert!(err <= 0.3, "ended {err:.3} m from the target");
}
