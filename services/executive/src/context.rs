//! The planner context of the paper: what the planner sees besides the instruction and the image.

use serde::{Deserialize, Serialize};

/// A planar pose (x, y, yaw) in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// The structured context sent with every planner request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct PlannerContext {
    /// The keyframe chosen last (None before the first request).
    pub previous_keyframe: Option<String>,
    /// Whether the previous goal finished (reached or timed out) and whether it succeeded.
    pub previous_finished: bool,
    pub previous_succeeded: bool,
    /// Consecutive failures of the current stage.
    pub failures_in_a_row: u32,
    pub robot_root: Pose2,
    pub robot_root_z: f64,
    /// Observed object centre (x, y, z) and yaw; None when not observed.
    pub object: Option<[f64; 4]>,
    /// Whether the object is held (as far as the robot knows).
    pub object_held: bool,
    /// Where the object must end (x, y, z, yaw).
    pub target_object: [f64; 4],
    /// Goal-reaching errors of the previous goal: root (m), joint RMSE (rad), object (m).
    pub goal_errors: [f64; 3],
    /// Object distance to the target, m (None when not observed).
    pub object_to_target_m: Option<f64>,
}
