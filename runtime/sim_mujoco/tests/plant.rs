//! The MuJoCo plant on its own: loading, joint mapping, PD law and clamp, state, determinism.
mod common;
use common::*;
use ipc_schemas::JointCommand;
use kino_robot::JOINTS;
use kino_sim_mujoco::{scenes_dir, Armature, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
use mujoco_rs::prelude::MjtObjBase;

fn plant_12dof() -> MujocoPlant {
    MujocoPlant::load(
        &SceneSpec::file(scene_12dof()),
        RobotConfig::default(),
        PlantOptions::default(),
    )
    .unwrap()
}

fn plant_29dof(cfg: RobotConfig) -> MujocoPlant {
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot_29dof());
    MujocoPlant::load(&scene, cfg, PlantOptions::default()).unwrap()
}

#[test]
fn the_library_runs_mujoco_3_17_0() {
    assert_eq!(kino_sim_mujoco::mujoco_version(), "3.17.0");
}

#[test]
fn the_12dof_reference_scene_maps_its_joints_to_sdk_indices_0_to_11_by_name() {
    let p = plant_12dof();
    assert_eq!(p.num_joints_present(), 12);
    for i in 0..29 {
        assert_eq!(p.has_joint(i), i < 12, "joint {i}");
    }
    assert!((p.timestep() - 0.002).abs() < 1e-15);
}

#[test]
fn the_initial_state_is_upright_at_the_models_qpos0() {
    let mut p = plant_12dof();
    let s = p.state();
    assert!((s.root_pos[2] - 0.793).abs() < 1e-6, "{:?}", s.root_pos);
    assert_eq!(s.imu_quat, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(s.projected_gravity, [0.0, 0.0, -1.0]);
    assert!(s.q.iter().all(|&q| q == 0.0));
    assert_ne!(
        s.flags & ipc_schemas::state_flags::GROUND_TRUTH,
        0,
        "root pose is flagged as ground truth"
    );
}

#[test]
fn the_pd_law_of_the_command_is_applied_and_clamped_to_the_effort_limit() {
    let mut p = plant_12dof();
    let mut c = JointCommand::default();
    // Joint 3 (left knee): kp 10 towards 0.5 rad, kd 1 towards 0.2 rad/s, 1 N·m feed-forward: 5 + 0.2 + 1.
    c.q[3] = 0.5;
    c.kp[3] = 10.0;
    c.dq[3] = 0.2;
    c.kd[3] = 1.0;
    c.tau_ff[3] = 1.0;
    // Joint 0 (left hip pitch, 88 N·m): a huge gain saturates.
    c.q[0] = 1.0;
    c.kp[0] = 1.0e4;
    // Joint 4 (left ankle pitch, 50 N·m): saturates the other way.
    c.q[4] = -1.0;
    c.kp[4] = 1.0e4;
    assert!(p.apply_command(&c));
    p.step();
    let tau = *p.applied_torque();
    assert!((tau[3] - 6.2).abs() < 1e-6, "knee {}", tau[3]);
    assert_eq!(tau[0], JOINTS[0].effort);
    assert_eq!(tau[4], -JOINTS[4].effort);
    // Joints the model lacks get nothing.
    assert!(tau[12..].iter().all(|&t| t == 0.0));
    let s = p.state();
    assert!((s.tau[0] - 88.0).abs() < 1e-6);
}

#[test]
fn a_command_with_a_nan_is_refused_and_the_previous_one_stays() {
    let mut p = plant_12dof();
    let mut good = JointCommand::default();
    good.kp[3] = 10.0;
    good.q[3] = 0.1;
    assert!(p.apply_command(&good));
    let mut bad = good;
    bad.q[5] = f32::NAN;
    assert!(!p.apply_command(&bad));
    assert_eq!(p.rejected_commands(), 1);
    p.step();
    assert!((p.applied_torque()[3] - 1.0).abs() < 1e-6);
}

#[test]
fn lockstep_runs_are_bit_identical() {
    let run = || {
        let mut p = plant_12dof();
        let mut c = p.hold_command();
        for k in 0..400 {
            c.q[0] = (k as f32 * 0.01).sin() * 0.3;
            p.apply_command(&c);
            p.step();
        }
        p.state()
    };
    let (a, b) = (run(), run());
    assert_eq!(a.q, b.q);
    assert_eq!(a.root_pos, b.root_pos);
    assert_eq!(a.dq, b.dq);
}

#[test]
fn the_timestep_is_configurable() {
    let opts = PlantOptions {
        timestep: Some(0.001),
        ..Default::default()
    };
    let mut p = MujocoPlant::load(
        &SceneSpec::file(scene_12dof()),
        RobotConfig::default(),
        opts,
    )
    .unwrap();
    p.step();
    p.step();
    assert!((p.time() - 0.002).abs() < 1e-12);
    let bad = PlantOptions {
        timestep: Some(0.0),
        ..Default::default()
    };
    assert!(
        MujocoPlant::load(&SceneSpec::file(scene_12dof()), RobotConfig::default(), bad).is_err()
    );
}

#[test]
fn the_29dof_robot_loads_into_the_project_scene_with_the_joint_table_armature() {
    let cfg = RobotConfig {
        armature: Armature::JointTable,
        ..RobotConfig::default()
    };
    let p = plant_29dof(cfg);
    assert_eq!(p.num_joints_present(), 29);
    let m = p.model();
    for j in JOINTS.iter() {
        // The project scenes attach the robot under the prefix `g1/`.
        let jid = m
            .name_to_id(MjtObjBase::mjOBJ_JOINT, &format!("g1/{}", j.name))
            .unwrap();
        let dof = m.jnt_dofadr()[jid] as usize;
        assert_eq!(m.dof_armature()[dof], j.armature, "{}", j.name);
    }
}

#[test]
fn the_scene_object_pose_and_size_are_published() {
    let mut p = plant_29dof(RobotConfig::default());
    let o = p.object_state().expect("the box-bucket scene has a box");
    assert!(
        (o.pos[0] - 1.0).abs() < 1e-6 && (o.pos[1] + 1.2).abs() < 1e-6,
        "{:?}",
        o.pos
    );
    assert!((o.half_extents[0] - 0.2355).abs() < 1e-6 && (o.half_extents[2] - 0.204).abs() < 1e-6);
    // The box settles on the floor under gravity (centre at its half height).
    for _ in 0..250 {
        p.step();
    }
    let o = p.object_state().unwrap();
    assert!((o.pos[2] - 0.204).abs() < 0.01, "{:?}", o.pos);
}

#[test]
fn the_29dof_imu_comes_from_the_pelvis_imu_site_and_reports_torso_imu() {
    let mut p = plant_29dof(RobotConfig::default());
    // Spin the root about world z and tilt it a little: the IMU gyro must equal the body-frame rate.
    {
        let d = p.data_mut();
        let q = d.qpos_mut();
        let a = 0.1f64;
        q[3] = (a / 2.0).cos();
        q[4] = (a / 2.0).sin();
        q[5] = 0.0;
        q[6] = 0.0;
        let v = d.qvel_mut();
        v[3] = 0.0;
        v[4] = 0.0;
        v[5] = 0.7;
    }
    let s = p.state();
    assert!(
        (s.base_ang_vel[2] - 0.7).abs() < 1e-6,
        "{:?}",
        s.base_ang_vel
    );
    // Gravity in a frame rolled by +0.1 rad about x: (0, -sin 0.1, -cos 0.1).
    assert!(
        (s.projected_gravity[1] + 0.1f32.sin()).abs() < 1e-6,
        "{:?}",
        s.projected_gravity
    );
    assert!((s.projected_gravity[2] + 0.1f32.cos()).abs() < 1e-6);
    assert_ne!(s.flags & ipc_schemas::state_flags::HAS_TORSO_IMU, 0);
}

#[test]
fn a_robot_config_file_sets_armature_and_hold_gains() {
    let cfg = RobotConfig::from_file(&scenes_dir().join("g1_29dof.toml")).unwrap();
    assert_eq!(cfg.armature, Armature::JointTable);
    for (i, j) in JOINTS.iter().enumerate() {
        let want_kd = if j.name.starts_with("waist") {
            15.0
        } else {
            j.hold_kd
        };
        assert_eq!(cfg.hold[i].kd, want_kd, "{}", j.name);
        assert_eq!(cfg.hold[i].kp, j.hold_kp);
    }
    assert_eq!(cfg, RobotConfig::default().with_stiff_waist());
    let mut c = RobotConfig::default();
    c.apply_hold_spec("waist=/15, elbow=60/3").unwrap();
    assert_eq!(c.hold[12].kd, 15.0);
    assert_eq!(c.hold[12].kp, 300.0);
    assert_eq!(c.hold[18].kp, 60.0);
    assert!(c.apply_hold_spec("nose=1/1").is_err());
    assert!(RobotConfig::from_toml("armature = \"magic\"").is_err());
}

#[test]
fn a_missing_robot_model_is_a_typed_error() {
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_flat.xml"), "/nonexistent/g1.xml");
    assert!(matches!(
        MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default()),
        Err(kino_sim_mujoco::SimError::Io { .. })
    ));
}
