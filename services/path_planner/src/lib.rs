//! KINO path planner: from the current root pose to the target locomotion keyframe's root pose, a
//! tangent-aligned circular arc or the shortest Dubins path (curvature ≤ 3 m⁻¹ by default), densely
//! sampled, then greedy intermediate goals (≤ 45° heading change, ≤ 2 m apart). See README.md for the
//! arc-vs-Dubins rule and why the Dubins solver is our own.

pub mod arc;
pub mod dubins;
pub mod geom;
pub mod path;
pub mod planner;
pub mod plot;
pub mod report;
pub mod service;

pub use dubins::{DubinsPath, Turn, Word};
pub use geom::{angle_diff, mod2pi, wrap_pi, Pose2, Rigid2};
pub use path::{Path, PathKind, Sample, Segment};
pub use planner::{
    plan, plan_path, select_goals, Goals, Limits, Plan, PlanError, Planner, MAX_GOALS,
};
pub use report::PlanReport;
pub use service::{handle_request, PathService};
