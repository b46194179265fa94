//! The planner context of the paper: what the planner sees besides the instruction and the image.
//!
//! The executive builds it, it travels as JSON in [`crate::VlmRequest::context_json`], and the `vlm_gateway` hands
//! the same JSON to the model (the system prompt explains every field). Every float in it is finite (the executive
//! never stores a non-finite observation), because JSON has no NaN: serde_json would write `null` and the receiver
//! would refuse the request.

use crate::geom::Pose2;

/// How far the robot ended from the previous goal, as control reported it when the goal finished.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GoalErrors {
    pub root_m: f64,
    pub joint_rmse_rad: f64,
    /// None when the goal involved no object or control reported no finite object error.
    pub object_m: Option<f64>,
}

/// The structured context sent with every planner request.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PlannerContext {
    /// The keyframe chosen last (None before the first request).
    pub previous_keyframe: Option<String>,
    /// Whether the previous goal finished (reached or timed out) and whether it succeeded.
    pub previous_finished: bool,
    pub previous_succeeded: bool,
    /// Consecutive failed goals (reset by a success).
    pub failures_in_a_row: u32,
    pub robot_root: Pose2,
    pub robot_root_z: f64,
    /// The full root orientation (w, x, y, z): a robot that fell over is visible here, not in the yaw.
    pub robot_root_quat: [f64; 4],
    /// Observed object centre (x, y, z) and yaw; None when not observed.
    pub object: Option<[f64; 4]>,
    /// Whether the object is held (as far as the robot knows).
    pub object_held: bool,
    /// Where the object must end (x, y, z, yaw); None while its height is not known yet (the executive takes it
    /// from the first observation of the object at rest when the task gives none).
    pub target_object: Option<[f64; 4]>,
    /// Goal-reaching errors of the previous goal; None before a goal finished.
    pub goal_errors: Option<GoalErrors>,
    /// Horizontal distance of the object to the target, m (None when not observed).
    pub object_to_target_m: Option<f64>,
}

impl Default for PlannerContext {
    fn default() -> Self {
        Self {
            previous_keyframe: None,
            previous_finished: false,
            previous_succeeded: false,
            failures_in_a_row: 0,
            robot_root: Pose2::default(),
            robot_root_z: 0.0,
            robot_root_quat: [1.0, 0.0, 0.0, 0.0],
            object: None,
            object_held: false,
            target_object: None,
            goal_errors: None,
            object_to_target_m: None,
        }
    }
}
