//! `kino bench retarget`: the reference G1 IK problem timed for DLS and QP next to mink in the same run.
//!
//! Problem (the one mink was measured on, `shared/notes/anchors.md`): from the knees-bent pose, pelvis 10 cm
//! lower with its orientation held, both soles held (position and orientation), both palms 25 cm forward and
//! 10 cm up (position only), a light posture task, joint limits, 20 iterations per solve.

use glam::DVec3;
use kino_retarget::ik::{IkOptions, IkSolver, Method, Task};
use kino_robot::{default_pose, G1Frames, Model};
use serde::Serialize;

use crate::stats::quantile;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The mink script, carried in the binary so the benchmark runs from any directory.
pub const MINK_SCRIPT: &str = include_str!("../scripts/bench_mink.py");

/// Timing and accuracy of one solver.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct SolverFigures {
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// Largest final position error over pelvis, soles and palms, mm.
    pub max_err_mm: f64,
}

/// The benchmark's JSON object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    pub dls: SolverFigures,
    pub qp: SolverFigures,
    pub mink: SolverFigures,
    pub trials: usize,
    pub iterations: usize,
    /// mink's own report (per-frame errors, versions), verbatim.
    pub mink_details: serde_json::Value,
    /// Whether the QP result stayed inside the joint limits.
    pub qp_within_limits: bool,
    pub qp_solves_per_run: usize,
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("Python not found at {0} — run tools/setup (or set KINO_PYTHON)")]
    NoPython(PathBuf),
    #[error("running mink: {0}")]
    Spawn(std::io::Error),
    #[error("mink baseline failed: {0}")]
    Mink(String),
    #[error("mink output is not the expected JSON: {0}")]
    MinkJson(serde_json::Error),
    #[error("IK failed in the benchmark: {0}")]
    Ik(#[from] kino_retarget::ik::IkError),
}

/// The benchmark problem: initial qpos and tasks.
pub fn problem(model: &Model) -> (Vec<f64>, Vec<Task>) {
    let f = G1Frames::new(model).expect("G1 frames");
    let mut q0 = model.qpos_zero();
    q0[2] = 0.76;
    q0[7..].copy_from_slice(&default_pose());
    let mut kin = model.kinematics();
    model.forward(&q0, &mut kin);
    let pose = |fr| model.frame_pose(&kin, fr);
    let up = |fr, d: DVec3| pose(fr).0 + d;
    let tol = Some(1e-3);
    let tasks = vec![
        Task::position(
            "pelvis",
            f.pelvis,
            up(f.pelvis, DVec3::new(0.0, 0.0, -0.10)),
            DVec3::ONE,
            tol,
        ),
        Task::orientation("pelvis_orientation", f.pelvis, pose(f.pelvis).1, 1.0, None),
        Task::position(
            "left_foot",
            f.left_foot,
            pose(f.left_foot).0,
            DVec3::ONE,
            tol,
        ),
        Task::orientation(
            "left_foot_orientation",
            f.left_foot,
            pose(f.left_foot).1,
            1.0,
            None,
        ),
        Task::position(
            "right_foot",
            f.right_foot,
            pose(f.right_foot).0,
            DVec3::ONE,
            tol,
        ),
        Task::orientation(
            "right_foot_orientation",
            f.right_foot,
            pose(f.right_foot).1,
            1.0,
            None,
        ),
        Task::position(
            "left_palm",
            f.left_palm,
            up(f.left_palm, DVec3::new(0.25, 0.0, 0.10)),
            DVec3::ONE,
            tol,
        ),
        Task::position(
            "right_palm",
            f.right_palm,
            up(f.right_palm, DVec3::new(0.25, 0.0, 0.10)),
            DVec3::ONE,
            tol,
        ),
    ];
    (q0, tasks)
}

/// Times one method: `trials` solves of exactly `iterations` steps each.
pub fn time_method(
    method: Method,
    trials: usize,
    iterations: usize,
) -> Result<(SolverFigures, bool, usize), BenchError> {
    let model = Model::g1();
    let (q0, tasks) = problem(&model);
    let mut solver = IkSolver::new(model.clone());
    let opts = IkOptions {
        method,
        max_iter: iterations,
        stop_early: false,
        restarts: 0,
        ..IkOptions::default()
    };
    let mut q = q0.clone();
    let mut times = Vec::with_capacity(trials);
    let mut report = None;
    for t in 0..trials + 20 {
        q.copy_from_slice(&q0);
        let start = Instant::now();
        let r = solver.solve(&mut q, &tasks, Some(&q0[7..]), &opts);
        let dt = start.elapsed().as_secs_f64() * 1e3;
        // The first 20 solves warm caches and are not timed.
        if t >= 20 {
            times.push(dt);
        }
        report = Some(r);
    }
    let report = match report.expect("at least one trial") {
        Ok(r) => r,
        Err(kino_retarget::ik::IkError::Unreachable { residuals, .. }) => {
            kino_retarget::ik::IkReport {
                method,
                iterations,
                converged: false,
                residuals,
                qp_solves: 0,
                restarts: 0,
            }
        }
        Err(e) => return Err(e.into()),
    };
    times.sort_by(f64::total_cmp);
    let max_err_mm = report
        .residuals
        .iter()
        .filter(|r| !r.name.ends_with("orientation"))
        .map(|r| r.error * 1e3)
        .fold(0.0, f64::max);
    let within = model
        .joints
        .iter()
        .all(|j| q[j.qpos] >= j.lower && q[j.qpos] <= j.upper);
    Ok((
        SolverFigures {
            p50_ms: quantile(&times, 0.5),
            p99_ms: quantile(&times, 0.99),
            max_err_mm,
        },
        within,
        report.qp_solves,
    ))
}

/// Runs mink on the same problem with the given Python and MJCF.
pub fn run_mink(
    python: &Path,
    mjcf: &Path,
    trials: usize,
    iterations: usize,
) -> Result<(SolverFigures, serde_json::Value), BenchError> {
    if !python.exists() {
        return Err(BenchError::NoPython(python.into()));
    }
    let out = std::process::Command::new(python)
        .arg("-c")
        .arg(MINK_SCRIPT)
        .arg(mjcf)
        .arg(trials.to_string())
        .arg(iterations.to_string())
        .output()
        .map_err(BenchError::Spawn)?;
    if !out.status.success() {
        return Err(BenchError::Mink(
            String::from_utf8_lossy(&out.stderr).into_owned(),
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(BenchError::MinkJson)?;
    let figs: SolverFigures = serde_json::from_value(v.clone()).map_err(BenchError::MinkJson)?;
    Ok((figs, v))
}

/// The whole benchmark.
pub fn run(
    python: &Path,
    mjcf: &Path,
    trials: usize,
    iterations: usize,
) -> Result<BenchReport, BenchError> {
    let (dls, _, _) = time_method(Method::Dls, trials, iterations)?;
    let (qp, qp_within_limits, qp_solves_per_run) = time_method(Method::Qp, trials, iterations)?;
    let (mink, mink_details) = run_mink(python, mjcf, trials, iterations)?;
    Ok(BenchReport {
        dls,
        qp,
        mink,
        trials,
        iterations,
        mink_details,
        qp_within_limits,
        qp_solves_per_run,
    })
}

/// Default locations: env `KINO_PYTHON` or `<workspace>/.venv/bin/python`; env `KINO_SHARED` or the shared
/// folder beside the workspace.
pub fn default_python() -> PathBuf {
    std::env::var_os("KINO_PYTHON")
        .map(Into::into)
        .unwrap_or_else(|| kino_launch::scenario::checkout_dir().join(".venv/bin/python"))
}

pub fn default_shared() -> PathBuf {
    kino_rt::shared_dir()
}
