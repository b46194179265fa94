//! `kino demo`: a [`Scenario`] under the supervisor, the control loop watched from a thread, and the executive's
//! summary read back into a [`DemoReport`]. Also the demo as a subprocess ([`demo_subprocess`]), which eval and
//! the end-to-end planner benchmark run.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ipc_schemas::{source, ControlMode, ControlStatus};

use crate::report::{
    read_report, DemoControl, DemoKeyframe, DemoPlanner, DemoReport, ExecutiveSummary, P50P99Max,
    ReportError, TimelineEntry,
};
use crate::scenario::Scenario;
use crate::spec::{Plan, PlanError};
use crate::supervise::{self, SuperviseError, UpOptions};

/// The paper's success criterion: the object within this distance of the target.
pub const SUCCESS_RADIUS_M: f64 = 0.3;

/// Why a demo produced no report.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error("creating {}: {source}", dir.display())]
    RunDir {
        dir: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Supervise(#[from] SuperviseError),
    #[error("the executive wrote no summary ({source}); see {logs}")]
    NoSummary { source: ReportError, logs: String },
    #[error("running kino demo: {0}")]
    Spawn(std::io::Error),
    #[error("kino demo printed no summary ({status}): {source}; stderr: {stderr}; logs in {logs}")]
    NoOutput {
        status: std::process::ExitStatus,
        source: serde_json::Error,
        stderr: String,
        logs: String,
    },
}

/// The name of a mode reason as the timeline shows it.
pub fn reason_name(r: u32) -> &'static str {
    ipc_schemas::ModeReason::try_from(r).map_or("other", |r| r.name())
}

/// One entry per change of (goal, mode, reason), so that a test can see which goal was held, for how long, and
/// that the loop never fell back to damping after standing up.
pub fn status_timeline(statuses: &[(f64, ControlStatus)]) -> Vec<TimelineEntry> {
    let mut out = Vec::new();
    let mut last: Option<(u64, u32, u32)> = None;
    for (t, s) in statuses {
        if last != Some((s.goal_id, s.mode, s.mode_reason)) {
            last = Some((s.goal_id, s.mode, s.mode_reason));
            let mode = ControlMode::from_u32(s.mode)
                .map(|m| format!("{m:?}"))
                .unwrap_or_else(|| format!("unknown({})", s.mode));
            out.push(TimelineEntry(
                *t,
                s.goal_id,
                mode,
                reason_name(s.mode_reason).into(),
            ));
        }
    }
    out
}

fn control_of(s: &ControlStatus, timeline: Vec<TimelineEntry>) -> DemoControl {
    DemoControl {
        ticks: s.ticks,
        overruns: s.overruns,
        skipped_ticks: s.skipped_ticks,
        wake_us: P50P99Max {
            p50: s.wake_p50_us,
            p99: s.wake_p99_us,
            max: s.wake_max_us,
        },
        compute_us: P50P99Max {
            p50: s.compute_p50_us,
            p99: s.compute_p99_us,
            max: s.compute_max_us,
        },
        loop_allocations: s.loop_allocations,
        safety_interventions: s.safety_interventions,
        rt_ok: s.rt_ok != 0,
        timeline: Some(timeline),
    }
}

/// Watches the loop's status on `root` until stopped; returns what it saw, stamped from `t0`.
fn watch(root: String, stop: Arc<AtomicBool>, t0: Instant) -> Vec<(f64, ControlStatus)> {
    let mut seen = Vec::new();
    let Ok(bus) = kino_bus::Bus::new(&root, "demo-watch", source::TEST) else {
        return seen;
    };
    let Ok(mut st) = bus.subscriber::<ControlStatus>() else {
        return seen;
    };
    while !stop.load(Ordering::Relaxed) {
        if st.poll() {
            if let Some(s) = st.latest() {
                seen.push((t0.elapsed().as_secs_f64(), *s));
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    seen
}

/// Runs the scenario to its end (the executive's exit, or its timeout + 30 s). `watch_executive`: the
/// executive's output goes to the terminal, the others' to `<run dir>/logs`.
pub fn run_demo(sc: &Scenario, watch_executive: bool) -> Result<DemoReport, DemoError> {
    run_demo_with(sc, watch_executive, None)
}

/// [`run_demo`], the supervisor writing its process table (names, pids, restarts) to `state_file` whenever it
/// changes (`kino chaos` picks the processes it kills from it).
pub fn run_demo_with(
    sc: &Scenario,
    watch_executive: bool,
    state_file: Option<&Path>,
) -> Result<DemoReport, DemoError> {
    kino_rt::paths::create_private_dir(&sc.run_dir).map_err(|source| DemoError::RunDir {
        dir: sc.run_dir.clone(),
        source,
    })?;
    let summary_path = sc.summary_path();
    let _ = std::fs::remove_file(&summary_path);
    // A new run starts its task afresh: a journal left in a reused run directory belongs to an older one.
    let _ = std::fs::remove_file(sc.journal_path());
    let _ = std::fs::remove_file(sc.sim_report_path());
    let plan = Plan::validate(sc.launch_file())?;
    let stop = Arc::new(AtomicBool::new(false));
    let t0 = Instant::now();
    let watcher = {
        let (root, stop) = (sc.root.clone(), stop.clone());
        std::thread::spawn(move || watch(root, stop, t0))
    };
    let opts = UpOptions {
        // The executive's timeout is in robot time under lockstep, which a loaded machine may run slower than
        // the wall clock: the supervisor waits three times as long before it ends the run.
        seconds: Some(if sc.lockstep {
            3.0 * sc.timeout_s + 60.0
        } else {
            sc.timeout_s + 30.0
        }),
        log_dir: Some(sc.run_dir.join("logs")),
        inherit_output: if watch_executive {
            vec!["executive".into()]
        } else {
            vec![]
        },
        exit_with: Some("executive".into()),
        state_file: state_file.map(Path::to_path_buf),
    };
    let ran = supervise::run(&plan, &opts);
    stop.store(true, Ordering::Relaxed);
    let statuses = watcher.join().unwrap_or_default();
    ran?;
    let summary: ExecutiveSummary =
        read_report(&summary_path).map_err(|source| DemoError::NoSummary {
            source,
            logs: format!("{}/logs", sc.run_dir.display()),
        })?;
    let control = statuses
        .last()
        .map(|(_, s)| control_of(s, status_timeline(&statuses)));
    // The figures a person checks (did it fall, did the object leave the floor) and the video, from the recording.
    let gif = sc.run_dir.join("demo.gif");
    // Stopped by SIGINT / SIGTERM: the figures still come from the recording, but no video — its rendering takes
    // minutes, and a demo asked to stop that goes on rendering looks hung (and is killed half-way by whoever
    // asked).
    let signalled = kino_rt::signals::stop_flag().load(Ordering::Relaxed);
    let render = sc.mujoco.as_ref().filter(|_| !signalled);
    if signalled && sc.mujoco.is_some() {
        eprintln!(
            "kino demo: stopped by signal {}: no video rendered",
            kino_rt::signals::last_signal()
        );
    }
    let (figures, video) = match sc.recording_path().filter(|p| p.is_file()) {
        Some(rec) => {
            if watch_executive && render.is_some() {
                eprintln!("kino demo: rendering the video from the recording …");
            }
            match crate::video::from_recording(&rec, render.map(|m| (m, gif.as_path()))) {
                Ok((f, v)) => (Some(f), v),
                Err(e) => {
                    eprintln!("kino demo: no figures or video from the recording: {e}");
                    (None, None)
                }
            }
        }
        None => (None, None),
    };
    let sim_report = std::fs::read_to_string(sc.sim_report_path())
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok());
    Ok(DemoReport {
        instruction: sc.instruction.clone(),
        object: sc.object.name().into(),
        backend: crate::scenario::Backend::of(sc.mujoco.is_some())
            .name()
            .into(),
        robot: sc.mujoco.as_ref().map(|m| m.robot.display().to_string()),
        fell: figures.map(|f| f.fell),
        pelvis_min_m: figures.map(|f| f.pelvis_min_m),
        object_lift_max_m: figures.and_then(|f| f.object_lift_max_m),
        root_error_m: summary.keyframes.last().and_then(|k| k.root_err_m),
        video: video.map(|v| v.path),
        task_complete: summary.task_complete,
        success: summary.success,
        object_error_m: summary.object_error_m,
        success_radius_m: SUCCESS_RADIUS_M,
        recording: sc.recording_path().map(|p| p.display().to_string()),
        keyframes: summary.keyframes.iter().map(DemoKeyframe::from).collect(),
        planner: DemoPlanner {
            kind: sc.planner.clone(),
            requests: summary.planner_requests,
            p50_ms: summary.planner_p50_ms,
            max_ms: summary.planner_max_ms,
            invalid_replies: summary.invalid_replies,
            failures: summary.planner_failures,
            fallback_used: summary.fallback_used,
        },
        control,
        resumes: summary.resumes,
        invalid_commands: sim_report
            .as_ref()
            .and_then(|v| v.get("invalid_commands").and_then(|n| n.as_u64())),
        object_source: if sc.perception && sc.mujoco.is_some() {
            "perception"
        } else {
            "simulator"
        }
        .into(),
        backend_object_error_m: sim_report
            .as_ref()
            .and_then(|v| v.get("object_final")?.as_array().cloned())
            .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]))
            .map(|p| ((p[0] - sc.target[0]).powi(2) + (p[1] - sc.target[1]).powi(2)).sqrt()),
        backend_object_lift_max_m: sim_report
            .as_ref()
            .and_then(|v| v.get("object_lift_max_m")?.as_f64()),
        backend_object_tilt_deg: sim_report
            .as_ref()
            .and_then(|v| v.get("object_final")?.as_array().cloned())
            .and_then(|a| Some([a.get(4)?.as_f64()?, a.get(5)?.as_f64()?]))
            .map(|[x, y]| tilt_deg(x, y)),
        wall_s: t0.elapsed().as_secs_f64(),
        run_dir: sc.run_dir.display().to_string(),
    })
}

/// The angle between a body's z axis and the vertical, degrees, from the x and y of its unit quaternion
/// (w, x, y, z): cos θ = 1 − 2(x² + y²).
fn tilt_deg(x: f64, y: f64) -> f64 {
    (1.0 - 2.0 * (x * x + y * y))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// `KINO demo --json ARGS --run-dir DIR` as a subprocess (`kino` is the CLI binary); its summary.
pub fn demo_subprocess(
    kino: &Path,
    args: &[String],
    run_dir: &Path,
) -> Result<DemoReport, DemoError> {
    // Eval and the planner bench measure planner logic over many runs: the kinematic plant unless a backend is named.
    let sim: &[&str] = if args.iter().any(|a| a == "--sim") {
        &[]
    } else {
        &["--sim", "kinematic"]
    };
    let mut cmd = std::process::Command::new(kino);
    cmd.args(["demo", "--json"])
        .args(sim)
        .args(args)
        .arg("--run-dir")
        .arg(run_dir);
    let parent = std::process::id();
    // SAFETY: the closure only makes async-signal-safe calls (see `child::stop_with_parent`); it allocates nothing.
    // The demo (and through its supervisor every process of the trial) stops when the caller's thread ends.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut cmd, move || {
            crate::child::stop_with_parent(parent)
        });
    }
    let out = cmd.output().map_err(DemoError::Spawn)?;
    serde_json::from_slice(&out.stdout).map_err(|source| {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: String = err
            .chars()
            .rev()
            .take(2000)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        DemoError::NoOutput {
            status: out.status,
            source,
            stderr: tail,
            logs: run_dir.display().to_string(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timeline_has_one_entry_per_change_of_goal_mode_or_reason() {
        let st = |goal_id, mode: ControlMode, reason| ControlStatus {
            goal_id,
            mode: mode as u32,
            mode_reason: reason,
            ..Default::default()
        };
        use ipc_schemas::mode_reason as m;
        let seen = [
            (0.0, st(0, ControlMode::Damping, m::STARTUP)),
            (0.1, st(0, ControlMode::Damping, m::STARTUP)),
            (0.2, st(0, ControlMode::HoldPose, m::STAND_UP_DONE)),
            (0.3, st(1, ControlMode::HoldPose, m::GOAL_RECEIVED)),
            (0.4, st(1, ControlMode::HoldPose, m::GOAL_RECEIVED)),
        ];
        let tl = status_timeline(&seen);
        assert_eq!(tl.len(), 3);
        assert_eq!(
            tl[1],
            TimelineEntry(0.2, 0, "HoldPose".into(), "stand_up_done".into())
        );
        assert_eq!(
            serde_json::to_string(&tl[2]).unwrap(),
            r#"[0.3,1,"HoldPose","goal_received"]"#
        );
    }
}
