//! The executive: the event-driven planning loop of the paper's planner figure.
//!
//! It holds the operator's instruction and asks the planner (the built-in task graph, or a VLM through the
//! `vlm_gateway` process) for the next keyframe **only when ready**: the robot and the object are stationary and the
//! current goal has had its minimum time; otherwise it keeps the current goal. The validated choice is realised by
//! the `retarget` service (whole body to the object when `object_to_manipulate`, root only otherwise) and, for
//! locomotion, the `path_planner` service; the goals go to `control`. It stops on `task_complete`, enforces retry
//! limits and a task timeout, and falls back to the built-in planner when the VLM is unreachable or keeps answering
//! invalidly — saying so.
//!
//! Every decision is a pure function of recorded inputs ([`Executive::step`]), so the loop is tested on recorded
//! state sequences without processes.

pub mod builtin;
pub mod executive;
pub mod journal;
pub mod realize;
pub mod vlm;

pub use builtin::BuiltinPlanner;
// The planner context is part of the bus vocabulary (it travels as JSON in `VlmRequest`).
pub use executive::{
    Choice, Executive, ExecutiveConfig, HeldRule, Inputs, Planner, PlannerError, Resume,
    StageRecord, Summary, WholeBodyReach,
};
pub use ipc_schemas::{GoalErrors, PlannerContext, Pose2};
pub use realize::{BusRealizer, RealizeError, Realizer};
pub use vlm::VlmBusPlanner;
