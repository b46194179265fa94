//! Serialisable summary of a plan (the JSON printed by `kino path plan --json`).

use crate::planner::Plan;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanReport {
    /// "arc" or "dubins".
    pub kind: String,
    /// The Dubins word ("LSR", …); `None` for an arc.
    pub word: Option<String>,
    /// Segment lengths (m).
    pub segments: Vec<f64>,
    /// Signed curvature of each segment (1/m, + is left).
    pub curvatures: Vec<f64>,
    pub length_m: f64,
    /// Goals as [x, y, yaw] in the world frame; the last is the target.
    pub goals: Vec<[f64; 3]>,
}

impl PlanReport {
    pub fn new(plan: &Plan) -> Self {
        let segs = plan.path.segments();
        Self {
            kind: plan.path.kind.name().to_string(),
            word: plan.path.kind.word().map(|w| w.as_str().to_string()),
            segments: segs.iter().map(|s| s.length).collect(),
            curvatures: segs.iter().map(|s| s.curvature).collect(),
            length_m: plan.path.length(),
            goals: plan.goals.as_slice().iter().map(|g| g.to_array()).collect(),
        }
    }
}
