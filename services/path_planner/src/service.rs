//! The bus side of the planner: `PathRequest` → `PathResponse` (ipc_schemas), never panicking.
//!
//! The response carries planar goals (x, y, yaw) in the world frame, the last one the request's goal
//! exactly; the executive attaches the target locomotion keyframe's joint targets to each of them when it
//! turns them into `Goal` messages.

use crate::geom::Pose2;
use crate::path::PathKind;
use crate::planner::{Limits, Plan, PlanError, Planner};
use ipc_schemas::{
    path_kind, source, status, Header, PathRequest, PathResponse, Text, MAX_PATH_GOALS,
};

// The goal buffer and the message have the same capacity, so a plan always fits its response.
const _: () = assert!(crate::planner::MAX_GOALS == MAX_PATH_GOALS);

/// The status code of a planning error.
pub fn status_of(e: &PlanError) -> u32 {
    match e {
        PlanError::NonFinite { .. } => status::NON_FINITE_INPUT,
        PlanError::PoseOutOfRange { .. } | PlanError::TooManySamples { .. } => {
            status::INVALID_INPUT
        }
        PlanError::LimitOutOfRange { .. } | PlanError::InconsistentLimits { .. } => {
            status::LIMITS_OUT_OF_RANGE
        }
        PlanError::Unreachable { .. } => status::UNREACHABLE,
        PlanError::TooManyGoals { .. } => status::TOO_MANY_GOALS,
    }
}

/// The limits a request asks for: each field 0 means "the default"; anything else is taken as given and
/// validated by the planner (so a negative or NaN limit is refused, not replaced).
pub fn limits_of(req: &PathRequest, defaults: &Limits) -> Limits {
    let pick = |v: f32, d: f64| if v == 0.0 { d } else { f64::from(v) };
    Limits {
        max_curvature: pick(req.max_curvature, defaults.max_curvature),
        max_heading_change_rad: pick(req.max_heading_change, defaults.max_heading_change_rad),
        max_displacement_m: pick(req.max_step, defaults.max_displacement_m),
        sample_step_m: pick(req.sample_step, defaults.sample_step_m),
        arc_heading_tol_rad: defaults.arc_heading_tol_rad,
    }
}

fn pose_of(v: &[f32; 3]) -> Pose2 {
    Pose2::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
}

/// Error text, cut at a character boundary to fit the message field.
fn error_text(msg: &str) -> Text<256> {
    let mut end = msg.len().min(Text::<256>::CAPACITY);
    while !msg.is_char_boundary(end) {
        end -= 1;
    }
    Text::new(&msg[..end]).unwrap_or_default()
}

/// A planner that keeps its sample buffer across requests.
#[derive(Clone, Debug)]
pub struct PathService {
    defaults: Limits,
    planner: Planner,
    seq: u64,
}

impl PathService {
    /// `defaults` fill the request fields left at 0; they are validated here.
    pub fn new(defaults: Limits) -> Result<Self, PlanError> {
        Ok(Self {
            defaults,
            planner: Planner::new(defaults)?,
            seq: 0,
        })
    }

    /// Answers one request. Every failure becomes a response with a status code and an error text.
    pub fn handle(&mut self, req: &PathRequest) -> PathResponse {
        self.seq += 1;
        let mut resp = PathResponse {
            header: Header::now(self.seq, source::PATH_PLANNER),
            request_id: req.request_id,
            ..Default::default()
        };
        match self.plan(req) {
            Ok(plan) => fill(&mut resp, &plan),
            Err(e) => {
                resp.status = status_of(&e);
                resp.kind = path_kind::NONE;
                resp.error = error_text(&e.to_string());
            }
        }
        resp
    }

    fn plan(&mut self, req: &PathRequest) -> Result<Plan, PlanError> {
        self.planner.set_limits(limits_of(req, &self.defaults))?;
        self.planner.plan(&pose_of(&req.start), &pose_of(&req.goal))
    }
}

/// Writes a successful plan into `resp`.
fn fill(resp: &mut PathResponse, plan: &Plan) {
    resp.status = status::OK;
    let segs = plan.path.segments();
    match plan.path.kind {
        PathKind::Arc => resp.kind = path_kind::ARC,
        PathKind::Dubins(w) => {
            resp.kind = path_kind::DUBINS;
            resp.word[..3].copy_from_slice(w.as_str().as_bytes());
        }
    }
    resp.num_segments = segs.len() as u32;
    for (dst, s) in resp.segments_m.iter_mut().zip(segs) {
        *dst = s.length as f32;
    }
    resp.length_m = plan.path.length() as f32;
    let goals = plan.goals.as_slice();
    resp.num_goals = goals.len() as u32;
    for (dst, g) in resp.goals.iter_mut().zip(goals) {
        *dst = [g.x as f32, g.y as f32, g.yaw as f32];
    }
}

/// One-shot form of [`PathService::handle`] with the default limits (allocates a sample buffer per call;
/// the service process keeps one [`PathService`] instead).
pub fn handle_request(req: &PathRequest) -> PathResponse {
    match PathService::new(Limits::default()) {
        Ok(mut s) => s.handle(req),
        Err(e) => PathResponse {
            request_id: req.request_id,
            status: status_of(&e),
            error: error_text(&e.to_string()),
            ..Default::default()
        },
    }
}
