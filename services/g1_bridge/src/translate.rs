//! Translation between the Unitree messages and the bus vocabulary (ipc_schemas), per SDK joint index.

use crate::codec::{ImuState, LowState};
use crate::safety::JointTargets;
use ipc_schemas::{state_flags, ControlMode, JointCommand, RobotState, NUM_JOINTS};

/// Gravity direction (0, 0, −1) of the world expressed in the body frame of orientation `q` (w, x, y, z):
/// Rᵀ·(0, 0, −1), i.e. minus the third row of R. The quaternion is normalised first; a degenerate one gives NaNs,
/// which control's state check rejects.
pub fn projected_gravity(q: [f32; 4]) -> [f32; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = q.map(|c| c / n);
    [
        -2.0 * (x * z - w * y),
        -2.0 * (y * z + w * x),
        -(1.0 - 2.0 * (x * x + y * y)),
    ]
}

/// Fills the bus robot state from a LowState (pelvis IMU) and, when present, the torso IMU. The bridge has no
/// state estimator: base linear velocity, root position and foot contacts stay zero and the root orientation is
/// the pelvis IMU's (its yaw drifts); control's observation on the real robot must not depend on them.
pub fn robot_state(
    out: &mut RobotState,
    s: &LowState,
    torso: Option<&ImuState>,
    applied_command_seq: u64,
    bridge_damping: bool,
) {
    let imu = &s.imu_state;
    out.tick = s.tick as u64;
    out.applied_command_seq = applied_command_seq;
    out.base_lin_vel = [0.0; 3];
    out.base_ang_vel = imu.gyroscope;
    out.imu_quat = imu.quaternion;
    out.projected_gravity = projected_gravity(imu.quaternion);
    out.accel = imu.accelerometer;
    for i in 0..NUM_JOINTS {
        let m = &s.motor_state[i];
        out.q[i] = m.q;
        out.dq[i] = m.dq;
        out.tau[i] = m.tau_est;
    }
    out.root_pos = [0.0; 3];
    out.root_quat = imu.quaternion;
    out.foot_contact = [0; 2];
    out.flags = 0;
    if bridge_damping {
        out.flags |= state_flags::BACKEND_DAMPING;
    }
    match torso {
        Some(t) => {
            out.torso_imu_quat = t.quaternion;
            out.torso_gyro = t.gyroscope;
            out.flags |= state_flags::HAS_TORSO_IMU;
        }
        None => {
            out.torso_imu_quat = [0.0; 4];
            out.torso_gyro = [0.0; 3];
        }
    }
}

/// The bridge-side view of a bus joint command. Every mode control sends with gains (damping included: control
/// chooses its damping gains) is forwarded if it passes the limits; `Passive` (zero gains, motors off) and unknown
/// modes become the bridge's own damping command instead: the G1 is always commanded with motors enabled, and a limp
/// robot falls harder than a damped one.
pub fn joint_targets(c: &JointCommand) -> JointTargets {
    let damping = !matches!(
        ControlMode::from_u32(c.mode),
        Some(
            ControlMode::Damping
                | ControlMode::StandUp
                | ControlMode::HoldPose
                | ControlMode::Policy
        )
    );
    JointTargets {
        seq: c.header.seq,
        stamp_ns: c.header.stamp_ns,
        damping,
        q: c.q,
        dq: c.dq,
        kp: c.kp,
        kd: c.kd,
        tau: c.tau_ff,
    }
}

/// The root state the G1 does not report, from the estimator fed with the translated state's own IMU and
/// encoders at the robot's tick (ms): root pose, base velocity and foot contacts, flagged
/// [`ESTIMATED`](state_flags::ESTIMATED) when the sample was accepted. A refused sample (non-finite, implausible,
/// not newer than the last) never reaches the filter; the state then keeps the translation's placeholders (root at
/// the origin, zero velocity) without the flag, and the loop's freshness rule applies. Allocation-free.
pub fn estimate_root(est: &mut kino_estimator::Estimator, out: &mut RobotState) {
    let sample = kino_estimator::Sample::from_robot_state(out, out.tick as f64 * 1e-3);
    let _ = est.update(&sample);
    est.estimate().write_to(out);
}
