//! The G1 29-DoF joint table in Unitree SDK order: the one source of truth for joint names, limits, effort and
//! velocity limits, default pose and hold gains.
//!
//! Facts from the Unitree G1 29-DoF rev 1.0 URDF (limits, effort, velocity) and from the deploy configurations
//! compiled in `shared/robots/g1/g1_joints.csv` (BeyondMimic/mjlab default pose, armature and gains; unitree_rl_gym
//! hold gains). A test checks this table against that CSV.

/// Number of actuated joints of the 29-DoF G1.
pub const NUM_JOINTS: usize = 29;

/// One actuated joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// URDF/MJCF joint name.
    pub name: &'static str,
    /// Position limits, rad.
    pub lower: f64,
    pub upper: f64,
    /// Effort limit, N·m (motor driver clamp).
    pub effort: f64,
    /// Velocity limit, rad/s.
    pub velocity: f64,
    /// Reflected rotor inertia, kg·m² (mjlab's armature).
    pub armature: f64,
    /// Default (knees-bent) pose, rad (BeyondMimic/mjlab).
    pub default_q: f64,
    /// Hold gains of the real-robot deploy configuration (unitree_rl_gym), used when no policy drives the joint.
    pub hold_kp: f64,
    pub hold_kd: f64,
    /// Position-servo gains of the mjlab/BeyondMimic actuators.
    pub servo_kp: f64,
    pub servo_kd: f64,
}

/// The joint table, SDK order (left leg 0–5, right leg 6–11, waist 12–14, left arm 15–21, right arm 22–28).
// One row per joint reads as the table it is; the limits are the URDF's numbers (e.g. 0.5236), not π fractions.
#[rustfmt::skip]
#[allow(clippy::approx_constant)]
pub const JOINTS: [Joint; NUM_JOINTS] = [
    Joint { name: "left_hip_pitch_joint", lower: -2.5307, upper: 2.8798, effort: 88.0, velocity: 32.0, armature: 0.01017752, default_q: -0.312, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 40.179239, servo_kd: 2.55789 },
    Joint { name: "left_hip_roll_joint", lower: -0.5236, upper: 2.9671, effort: 139.0, velocity: 20.0, armature: 0.025101925, default_q: 0.0, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 99.098428, servo_kd: 6.308802 },
    Joint { name: "left_hip_yaw_joint", lower: -2.7576, upper: 2.7576, effort: 88.0, velocity: 32.0, armature: 0.01017752, default_q: 0.0, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 40.179239, servo_kd: 2.55789 },
    Joint { name: "left_knee_joint", lower: -0.08727, upper: 2.8798, effort: 139.0, velocity: 20.0, armature: 0.025101925, default_q: 0.669, hold_kp: 150.0, hold_kd: 4.0, servo_kp: 99.098428, servo_kd: 6.308802 },
    Joint { name: "left_ankle_pitch_joint", lower: -0.87267, upper: 0.5236, effort: 50.0, velocity: 37.0, armature: 0.00721945, default_q: -0.363, hold_kp: 40.0, hold_kd: 2.0, servo_kp: 28.501246, servo_kd: 1.814446 },
    Joint { name: "left_ankle_roll_joint", lower: -0.2618, upper: 0.2618, effort: 50.0, velocity: 37.0, armature: 0.00721945, default_q: 0.0, hold_kp: 40.0, hold_kd: 2.0, servo_kp: 28.501246, servo_kd: 1.814446 },
    Joint { name: "right_hip_pitch_joint", lower: -2.5307, upper: 2.8798, effort: 88.0, velocity: 32.0, armature: 0.01017752, default_q: -0.312, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 40.179239, servo_kd: 2.55789 },
    Joint { name: "right_hip_roll_joint", lower: -2.9671, upper: 0.5236, effort: 139.0, velocity: 20.0, armature: 0.025101925, default_q: 0.0, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 99.098428, servo_kd: 6.308802 },
    Joint { name: "right_hip_yaw_joint", lower: -2.7576, upper: 2.7576, effort: 88.0, velocity: 32.0, armature: 0.01017752, default_q: 0.0, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 40.179239, servo_kd: 2.55789 },
    Joint { name: "right_knee_joint", lower: -0.08727, upper: 2.8798, effort: 139.0, velocity: 20.0, armature: 0.025101925, default_q: 0.669, hold_kp: 150.0, hold_kd: 4.0, servo_kp: 99.098428, servo_kd: 6.308802 },
    Joint { name: "right_ankle_pitch_joint", lower: -0.87267, upper: 0.5236, effort: 50.0, velocity: 37.0, armature: 0.00721945, default_q: -0.363, hold_kp: 40.0, hold_kd: 2.0, servo_kp: 28.501246, servo_kd: 1.814446 },
    Joint { name: "right_ankle_roll_joint", lower: -0.2618, upper: 0.2618, effort: 50.0, velocity: 37.0, armature: 0.00721945, default_q: 0.0, hold_kp: 40.0, hold_kd: 2.0, servo_kp: 28.501246, servo_kd: 1.814446 },
    Joint { name: "waist_yaw_joint", lower: -2.618, upper: 2.618, effort: 88.0, velocity: 32.0, armature: 0.01017752, default_q: 0.0, hold_kp: 300.0, hold_kd: 3.0, servo_kp: 40.179239, servo_kd: 2.55789 },
    Joint { name: "waist_roll_joint", lower: -0.52, upper: 0.52, effort: 50.0, velocity: 37.0, armature: 0.00721945, default_q: 0.0, hold_kp: 300.0, hold_kd: 3.0, servo_kp: 28.501246, servo_kd: 1.814446 },
    Joint { name: "waist_pitch_joint", lower: -0.52, upper: 0.52, effort: 50.0, velocity: 37.0, armature: 0.00721945, default_q: 0.0, hold_kp: 300.0, hold_kd: 3.0, servo_kp: 28.501246, servo_kd: 1.814446 },
    Joint { name: "left_shoulder_pitch_joint", lower: -3.0892, upper: 2.6704, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.2, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "left_shoulder_roll_joint", lower: -1.5882, upper: 2.2515, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.2, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "left_shoulder_yaw_joint", lower: -2.618, upper: 2.618, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.0, hold_kp: 50.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "left_elbow_joint", lower: -1.0472, upper: 2.0944, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.6, hold_kp: 50.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "left_wrist_roll_joint", lower: -1.97222, upper: 1.97222, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.0, hold_kp: 20.0, hold_kd: 1.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "left_wrist_pitch_joint", lower: -1.61443, upper: 1.61443, effort: 5.0, velocity: 22.0, armature: 0.00425, default_q: 0.0, hold_kp: 20.0, hold_kd: 1.0, servo_kp: 16.778327, servo_kd: 1.068142 },
    Joint { name: "left_wrist_yaw_joint", lower: -1.61443, upper: 1.61443, effort: 5.0, velocity: 22.0, armature: 0.00425, default_q: 0.0, hold_kp: 20.0, hold_kd: 1.0, servo_kp: 16.778327, servo_kd: 1.068142 },
    Joint { name: "right_shoulder_pitch_joint", lower: -3.0892, upper: 2.6704, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.2, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "right_shoulder_roll_joint", lower: -2.2515, upper: 1.5882, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: -0.2, hold_kp: 100.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "right_shoulder_yaw_joint", lower: -2.618, upper: 2.618, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.0, hold_kp: 50.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "right_elbow_joint", lower: -1.0472, upper: 2.0944, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.6, hold_kp: 50.0, hold_kd: 2.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "right_wrist_roll_joint", lower: -1.97222, upper: 1.97222, effort: 25.0, velocity: 37.0, armature: 0.003609725, default_q: 0.0, hold_kp: 20.0, hold_kd: 1.0, servo_kp: 14.250623, servo_kd: 0.907223 },
    Joint { name: "right_wrist_pitch_joint", lower: -1.61443, upper: 1.61443, effort: 5.0, velocity: 22.0, armature: 0.00425, default_q: 0.0, hold_kp: 20.0, hold_kd: 1.0, servo_kp: 16.778327, servo_kd: 1.068142 },
    Joint { name: "right_wrist_yaw_joint", lower: -1.61443, upper: 1.61443, effort: 5.0, velocity: 22.0, armature: 0.00425, default_q: 0.0, hold_kp: 20.0, hold_kd: 1.0, servo_kp: 16.778327, servo_kd: 1.068142 },
];

/// SDK index of a joint by name.
pub fn joint_index(name: &str) -> Option<usize> {
    JOINTS.iter().position(|j| j.name == name)
}

/// Joint names in SDK order.
pub fn joint_names() -> [&'static str; NUM_JOINTS] {
    let mut n = [""; NUM_JOINTS];
    for (i, j) in JOINTS.iter().enumerate() {
        n[i] = j.name;
    }
    n
}

/// Default pose as an array (rad).
pub fn default_pose() -> [f64; NUM_JOINTS] {
    let mut q = [0.0; NUM_JOINTS];
    for (i, j) in JOINTS.iter().enumerate() {
        q[i] = j.default_q;
    }
    q
}
