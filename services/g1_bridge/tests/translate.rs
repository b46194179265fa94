//! LowState (+ torso IMU) → bus RobotState, and bus JointCommand → safety targets.

use ipc_schemas::{state_flags, ControlMode, JointCommand, RobotState, NUM_JOINTS};
use kino_g1_bridge::codec::{ImuState, LowState};
use kino_g1_bridge::translate::{joint_targets, projected_gravity, robot_state};

fn close(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
}

#[test]
fn projected_gravity_follows_the_body_orientation() {
    assert!(
        close(projected_gravity([1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, -1.0]),
        "upright"
    );
    // Rotated +90° about y (w = cos 45°, y = sin 45°): R maps body x to world −z, so world down is body +x.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    assert!(close(projected_gravity([h, 0.0, h, 0.0]), [1.0, 0.0, 0.0]));
    // Rotated +90° about x: R maps body y to world +z, so world down is body −y.
    assert!(close(projected_gravity([h, h, 0.0, 0.0]), [0.0, -1.0, 0.0]));
    // A pure yaw does not change gravity, and a non-unit quaternion is normalised.
    assert!(close(
        projected_gravity([2.0 * h, 0.0, 0.0, 2.0 * h]),
        [0.0, 0.0, -1.0]
    ));
}

#[test]
fn the_robot_state_carries_every_lowstate_field_per_sdk_index_and_the_torso_imu() {
    let mut s = LowState {
        tick: 77,
        mode_machine: 5,
        ..LowState::default()
    };
    s.imu_state.quaternion = [1.0, 0.0, 0.0, 0.0];
    s.imu_state.gyroscope = [0.1, 0.2, 0.3];
    s.imu_state.accelerometer = [0.0, 0.1, 9.8];
    for i in 0..35 {
        s.motor_state[i].q = i as f32 * 0.1;
        s.motor_state[i].dq = -(i as f32);
        s.motor_state[i].tau_est = i as f32 * 2.0;
    }
    let torso = ImuState {
        quaternion: [0.5, 0.5, 0.5, 0.5],
        gyroscope: [1.0, 2.0, 3.0],
        ..ImuState::default()
    };
    let mut out = RobotState::default();
    robot_state(&mut out, &s, Some(&torso), 42, false);
    assert_eq!((out.tick, out.applied_command_seq), (77, 42));
    assert_eq!(out.imu_quat, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(out.base_ang_vel, [0.1, 0.2, 0.3]);
    assert_eq!(out.accel, [0.0, 0.1, 9.8]);
    for i in 0..NUM_JOINTS {
        assert_eq!(
            (out.q[i], out.dq[i], out.tau[i]),
            (i as f32 * 0.1, -(i as f32), i as f32 * 2.0)
        );
    }
    assert_eq!(out.torso_imu_quat, [0.5, 0.5, 0.5, 0.5]);
    assert_eq!(out.torso_gyro, [1.0, 2.0, 3.0]);
    assert_eq!(out.flags, state_flags::HAS_TORSO_IMU);
    robot_state(&mut out, &s, None, 0, true);
    assert_eq!(
        out.flags,
        state_flags::BACKEND_DAMPING,
        "no torso IMU any more, and the bridge is damping"
    );
    assert_eq!(out.torso_imu_quat, [0.0; 4]);
}

#[test]
fn passive_and_unknown_modes_become_bridge_damping_and_the_rest_is_forwarded() {
    let mut c = JointCommand::default();
    c.header.seq = 9;
    c.header.stamp_ns = 123;
    c.q[3] = 0.5;
    c.tau_ff[4] = 1.5;
    for (mode, damping) in [
        (ControlMode::Passive as u32, true),
        (ControlMode::Damping as u32, false),
        (ControlMode::StandUp as u32, false),
        (ControlMode::HoldPose as u32, false),
        (ControlMode::Policy as u32, false),
        (99, true),
    ] {
        c.mode = mode;
        let t = joint_targets(&c);
        assert_eq!(t.damping, damping, "mode {mode}");
        assert_eq!((t.seq, t.stamp_ns, t.q[3], t.tau[4]), (9, 123, 0.5, 1.5));
    }
}

#[test]
fn a_standing_robots_lowstate_gets_an_estimated_root_and_a_nan_sample_only_drops_the_flag() {
    use kino_g1_bridge::translate::estimate_root;
    let mut est =
        kino_estimator::Estimator::g1(kino_estimator::EstimatorConfig::default()).unwrap();
    let mut s = LowState::default();
    s.imu_state.quaternion = [1.0, 0.0, 0.0, 0.0];
    s.imu_state.accelerometer = [0.0, 0.0, 9.81];
    for (i, q) in kino_robot::default_pose().iter().enumerate() {
        s.motor_state[i].q = *q as f32;
    }
    let mut out = RobotState::default();
    // 1 s at 500 Hz: the G1's tick counts milliseconds.
    for k in 0..500 {
        s.tick = 2 * k;
        robot_state(&mut out, &s, None, 0, false);
        estimate_root(&mut est, &mut out);
    }
    assert_ne!(out.flags & state_flags::ESTIMATED, 0, "{:?}", out.flags);
    let z = out.root_pos[2];
    assert!((z - 0.76).abs() < 0.05, "standing pelvis height {z}");
    assert!(
        out.base_lin_vel.iter().all(|v| v.abs() < 1e-3),
        "{:?}",
        out.base_lin_vel
    );
    assert_eq!(out.foot_contact, [1, 1]);
    // A NaN gyro: the flag drops, the filter keeps its state.
    s.tick += 2;
    s.imu_state.gyroscope = [f32::NAN, 0.0, 0.0];
    robot_state(&mut out, &s, None, 0, false);
    estimate_root(&mut est, &mut out);
    assert_eq!(
        out.flags & state_flags::ESTIMATED,
        0,
        "a refused sample is not an estimate"
    );
    assert_eq!(est.counters().non_finite, 1);
    s.tick += 2;
    s.imu_state.gyroscope = [0.0; 3];
    robot_state(&mut out, &s, None, 0, false);
    estimate_root(&mut est, &mut out);
    assert_ne!(out.flags & state_flags::ESTIMATED, 0);
    assert!(
        (out.root_pos[2] - z).abs() < 1e-3,
        "the estimate went on where it was: {}",
        out.root_pos[2]
    );
}
