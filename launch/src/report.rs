//! Typed reports: what the processes write with `--report-json` / `--summary-json`, read back as structs, and
//! the demo's own summary (`kino demo --json`), which eval and the planner benchmark read back the same way.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

pub use kino_control::{LoopReport, Percentiles};
pub use kino_executive::{StageRecord, Summary as ExecutiveSummary};
pub use kino_rt::RtReport;
pub use kino_sim::process::BackendReport;

/// `control --report-json`: the loop's statistics and what the real-time set-up was granted.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ControlReport {
    #[serde(rename = "loop")]
    pub loop_report: LoopReport,
    pub rt: RtReport,
}

/// A report file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("reading {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{} is not the expected report: {source}", path.display())]
    Parse {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// Reads a JSON report file into its type.
pub fn read_report<T: DeserializeOwned>(path: &Path) -> Result<T, ReportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::Read {
        path: path.into(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ReportError::Parse {
        path: path.into(),
        source,
    })
}

/// p50 / p99 / max of a distribution, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct P50P99Max<T> {
    pub p50: T,
    pub p99: T,
    pub max: T,
}

/// One chosen keyframe in the demo's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoKeyframe {
    pub name: String,
    pub start_s: f64,
    pub end_s: Option<f64>,
    pub succeeded: Option<bool>,
    pub root_err_m: Option<f64>,
    pub joint_rmse_rad: Option<f64>,
    pub object_err_m: Option<f64>,
}

impl From<&StageRecord> for DemoKeyframe {
    fn from(k: &StageRecord) -> Self {
        Self {
            name: k.name.clone(),
            start_s: k.start_s,
            end_s: k.end_s,
            succeeded: k.succeeded,
            root_err_m: k.root_err_m,
            joint_rmse_rad: k.joint_rmse_rad,
            object_err_m: k.object_err_m,
        }
    }
}

/// The planner's figures in the demo's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoPlanner {
    /// `builtin`, or the `--planner` spec.
    pub kind: String,
    pub requests: usize,
    pub p50_ms: f64,
    pub max_ms: f64,
    pub invalid_replies: u32,
    pub failures: u32,
    pub fallback_used: bool,
}

/// One change of the control loop's (goal, mode, reason) as the demo watched it: `[t_s, goal_id, mode, reason]`
/// (t from the demo's start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimelineEntry(pub f64, pub u64, pub String, pub String);

/// The control loop's last status in the demo's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoControl {
    pub ticks: u64,
    pub overruns: u64,
    pub skipped_ticks: u64,
    pub wake_us: P50P99Max<f32>,
    pub compute_us: P50P99Max<f32>,
    pub loop_allocations: u64,
    pub safety_interventions: u64,
    pub rt_ok: bool,
    /// Left out where the figures are compared (the end-to-end planner benchmark).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeline: Option<Vec<TimelineEntry>>,
}

/// `kino demo --json`: one summary object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoReport {
    pub instruction: String,
    pub object: String,
    /// `mujoco` (physics) or `kinematic` (the fast plant: follows goals exactly, carries by rule).
    pub backend: String,
    /// The robot MJCF (MuJoCo only).
    pub robot: Option<String>,
    /// From the recording (absent without one): the pelvis went below 0.3 m, its lowest height after the first
    /// second, and the object's highest centre above its first recorded height.
    pub fell: Option<bool>,
    pub pelvis_min_m: Option<f64>,
    pub object_lift_max_m: Option<f64>,
    /// The root error of the last stage, m (as control measured it against that stage's goal).
    pub root_error_m: Option<f64>,
    /// The run rendered from the recording, third-person camera (MuJoCo with a recording only).
    pub video: Option<String>,
    pub task_complete: bool,
    pub success: bool,
    pub object_error_m: Option<f64>,
    pub success_radius_m: f64,
    pub recording: Option<String>,
    pub keyframes: Vec<DemoKeyframe>,
    pub planner: DemoPlanner,
    pub control: Option<DemoControl>,
    /// Times a restarted executive resumed the task from its journal.
    #[serde(default)]
    pub resumes: u32,
    /// Joint commands the backend refused (non-finite, out of limits), from its report (absent if it wrote none).
    #[serde(default)]
    pub invalid_commands: Option<u64>,
    /// Where the runtime's object state came from: `simulator` (ground truth) or `perception` (the head camera's
    /// tags and the hands' hold). With perception, `object_error_m` and the recording's object figures are what
    /// the robot perceived; `backend_object_error_m` is the physics' own.
    #[serde(default)]
    pub object_source: String,
    /// Horizontal distance of the object's final position in the backend (its physics, never a goal or a
    /// perception) from the target, m, from the backend's report.
    #[serde(default)]
    pub backend_object_error_m: Option<f64>,
    /// The object's highest centre above its start in the backend (its physics), m, from the backend's report.
    #[serde(default)]
    pub backend_object_lift_max_m: Option<f64>,
    /// The object's final tilt from upright in the backend (its physics), degrees: about 0 standing on its
    /// bottom, 90 on a side.
    #[serde(default)]
    pub backend_object_tilt_deg: Option<f64>,
    pub wall_s: f64,
    pub run_dir: String,
}

impl DemoReport {
    /// Whether a keyframe whose name contains `tag` succeeded.
    pub fn stage_succeeded(&self, tag: &str) -> bool {
        self.keyframes
            .iter()
            .any(|k| k.name.contains(tag) && k.succeeded == Some(true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_control_report_reads_back_what_control_writes() {
        let text = r#"{"loop": {"ticks": 10, "overruns": 1, "skipped_ticks": 0,
            "wake_latency_us": {"p50": 5, "p99": 9, "p999": 12, "max": 20},
            "compute_us": {"p50": 1, "p99": 2, "p999": 3, "max": 4},
            "allocations_in_loop": 0, "voluntary_switches_per_tick": 1.0, "involuntary_switches": 2,
            "safety_interventions": 0, "publish_errors": 0, "final_mode": "hold_pose"},
            "rt": {"affinity": "granted", "fifo": {"refused": "EPERM"}, "mlockall": "skipped",
            "prefault_stack_bytes": 0}}"#;
        let r: ControlReport = serde_json::from_str(text).unwrap();
        assert_eq!(r.loop_report.wake_latency_us.p99, 9);
        assert_eq!(r.loop_report.final_mode, "hold_pose");
        assert!(!r.rt.all_granted());
        let again: ControlReport =
            serde_json::from_value(serde_json::to_value(&r).unwrap()).unwrap();
        assert_eq!(again.loop_report.ticks, 10);
    }

    #[test]
    fn a_report_file_that_is_not_json_names_the_file() {
        let p = std::env::temp_dir().join(format!("kino-report-{}.json", std::process::id()));
        std::fs::write(&p, "not json").unwrap();
        let e = read_report::<BackendReport>(&p).unwrap_err();
        assert!(e.to_string().contains(&p.display().to_string()), "{e}");
        let _ = std::fs::remove_file(&p);
    }
}
