//! `kino chaos`: tasks run under the supervisor while a seeded killer sends SIGKILL to random non-control
//! processes (executive, retarget, path planner, recorder, and the VLM gateway when a VLM plans) at random
//! intervals. The supervisor restarts them,
//! the executive resumes from its journal, and the report compares the control loop with a run of the same
//! layouts without kills, in the same invocation: each layout without kills right before it with kills.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::demo::{run_demo_with, DemoError};
use crate::eval::{Layout, Layouts};
use crate::report::DemoReport;
use crate::scenario::{MujocoFiles, Object, Scenario};

/// The processes the killer may pick: everything but the balance loop and the robot backend.
pub const KILLABLE: [&str; 5] = [
    "executive",
    "retarget",
    "path_planner",
    "recorder",
    "vlm_gateway",
];

/// Gives each run its planner spec (`ollama:http://…#model`), e.g. a fresh local test server per run; `Err` is
/// the reason it could not.
#[derive(Clone)]
pub struct PlannerFactory(pub Arc<PlannerFn>);

/// Run root → planner spec, or why there is none.
pub type PlannerFn = dyn Fn(&str) -> Result<String, String> + Send + Sync;

impl std::fmt::Debug for PlannerFactory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PlannerFactory")
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct ChaosConfig {
    pub tasks: usize,
    /// Kills over the whole chaos phase; spread evenly over the tasks.
    pub kills: usize,
    pub seed: u64,
    /// `None`: the kinematic plant.
    pub mujoco: Option<MujocoFiles>,
    /// MuJoCo in lockstep with control (else in real time, control on its own timer).
    pub lockstep: bool,
    /// Interval between kills, s (uniform).
    pub interval_s: (f64, f64),
    pub timeout_s: f64,
    /// Run directories go below this.
    pub out_dir: PathBuf,
    /// Also run the layouts without kills first (the loop figures' baseline).
    pub baseline: bool,
    /// `None`: the executive's built-in planner; else a VLM planner through the `vlm_gateway` process (which the
    /// killer may then pick too).
    pub planner: Option<PlannerFactory>,
}

/// The loop's figures over a phase (every task's run).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoopFigures {
    pub ticks: u64,
    pub overruns: u64,
    pub loop_allocations: u64,
    /// Worst per-run wake latency p99 and max, µs (the control status's own histogram of each run).
    pub wake_p99_us: f32,
    pub wake_max_us: f32,
    /// Median over the runs of their wake p99, µs.
    pub wake_p99_median_us: f32,
}

/// One task's run.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosRun {
    pub layout: Layout,
    pub kills: Vec<(f64, String)>,
    pub restarts: BTreeMap<String, u32>,
    pub task_complete: bool,
    /// The executive's success, and the object where the backend's own final pose says (the physics' pose, not
    /// the object state the executive judged by) within the success radius of the target.
    pub success: bool,
    pub object_error_m: Option<f64>,
    /// The backend's final object pose from the target, m (its report; absent if it wrote none).
    pub backend_object_error_m: Option<f64>,
    pub resumes: u32,
    /// The executive fell back to the built-in planner in this run.
    pub fallback_used: bool,
    pub invalid_commands: Option<u64>,
    /// The recording files the run left (a restarted recorder continues in a new file) and their bytes.
    pub recording_files: usize,
    pub recording_bytes: u64,
    /// Per killed recorder's file: the time from its last readable message to the kill, s (what a kill -9 cost
    /// the recording beyond the recorder's downtime; the recorder closes a chunk every 0.5 s).
    pub recording_lost_before_kill_s: Vec<f64>,
    pub wall_s: f64,
    pub run_dir: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct LoopComparison {
    pub chaos: LoopFigures,
    pub baseline: Option<LoopFigures>,
    /// chaos / baseline of the per-run wake p99 medians.
    pub wake_p99_ratio: Option<f64>,
    /// The median over the layouts of each layout's wake p99 with kills over its p99 without (the two runs back to
    /// back), and the per-layout ratios.
    pub wake_p99_ratio_paired_median: Option<f64>,
    pub wake_p99_ratio_paired: Vec<f64>,
}

/// `kino chaos --json`.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosReport {
    pub backend: String,
    pub seed: u64,
    pub kills: BTreeMap<String, u64>,
    pub kills_total: u64,
    pub restarts: BTreeMap<String, u32>,
    pub tasks: usize,
    pub tasks_completed: usize,
    pub tasks_successful: usize,
    pub baseline_tasks_successful: Option<usize>,
    pub invalid_commands: u64,
    /// Runs in which a restarted executive resumed the task from its journal.
    pub resumed_mid_task: usize,
    /// `builtin`, or the first run's VLM planner spec.
    pub planner: String,
    /// Runs whose executive fell back to the built-in planner (a VLM request failed: a killed gateway not back
    /// within the grace period, or one killed while the model was answering).
    pub runs_with_fallback: usize,
    /// The largest [`ChaosRun::recording_lost_before_kill_s`] of every run, s.
    pub recording_lost_before_kill_max_s: Option<f64>,
    #[serde(rename = "loop")]
    pub loop_figures: LoopComparison,
    pub runs: Vec<ChaosRun>,
}

#[derive(Debug, thiserror::Error)]
pub enum ChaosError {
    #[error("chaos task {task}: {source}")]
    Run { task: usize, source: DemoError },
    #[error("chaos task {task}: no planner: {reason}")]
    Planner { task: usize, reason: String },
}

fn scenario(
    cfg: &ChaosConfig,
    layout: Layout,
    tag: &str,
    i: usize,
) -> Result<Scenario, ChaosError> {
    let root = format!("chaos-{tag}-{i}-{}", std::process::id());
    let planner = match &cfg.planner {
        None => "builtin".to_string(),
        Some(f) => (f.0)(&root).map_err(|reason| ChaosError::Planner { task: i, reason })?,
    };
    Ok(Scenario {
        root: root.clone(),
        instruction: "Pick up the box and place it at the target.".into(),
        object: Object::Box,
        planner,
        target: layout.target,
        object_at: layout.object,
        object_half: Object::Box.half_extents(),
        lockstep: cfg.mujoco.is_some() && cfg.lockstep,
        mujoco: cfg.mujoco.clone(),
        timeout_s: cfg.timeout_s,
        run_dir: cfg.out_dir.join(&root),
        record: crate::bin_dir().join("recorder").is_file(),
        foxglove: None,
        ncpu: kino_rt::num_cpus(),
        // The kills of a whole run may land on one process: never let the budget end the task.
        restart_budget: 10_000,
        perception: false,
    })
}

#[derive(serde::Deserialize)]
struct Row {
    name: String,
    pid: Option<u32>,
    restarts: u32,
}

fn read_table(path: &Path) -> Vec<Row> {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

/// Kills random killable processes of the run whose process table is at `table` until `stop`, or `budget` kills.
fn killer(
    table: PathBuf,
    stop: Arc<AtomicBool>,
    budget: usize,
    interval_s: (f64, f64),
    seed: u64,
    log: Arc<Mutex<Vec<Kill>>>,
    total: Arc<AtomicU64>,
) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let t0 = Instant::now();
    let mut done = 0;
    while done < budget && !stop.load(Ordering::Relaxed) {
        let wait = rng.random_range(interval_s.0..interval_s.1.max(interval_s.0 + 1e-3));
        let until = Instant::now() + Duration::from_secs_f64(wait);
        while Instant::now() < until {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let rows = read_table(&table);
        let live: Vec<&Row> = rows
            .iter()
            .filter(|r| r.pid.is_some() && KILLABLE.contains(&r.name.as_str()))
            .collect();
        if live.is_empty() {
            continue;
        }
        let r = live[rng.random_range(0..live.len())];
        let Some(pid) = r.pid.and_then(|p| i32::try_from(p).ok()) else {
            continue;
        };
        // SAFETY: kill(2) with a pid the supervisor reported for its own child and SIGKILL; no memory is shared.
        let rc = unsafe { libc::kill(pid, libc::SIGKILL) };
        if rc == 0 {
            done += 1;
            total.fetch_add(1, Ordering::Relaxed);
            log.lock().unwrap_or_else(|e| e.into_inner()).push(Kill {
                t_s: t0.elapsed().as_secs_f64(),
                name: r.name.clone(),
                monotonic_ns: ipc_schemas::monotonic_ns(),
            });
        }
    }
}

/// One kill: since the killer started, the process, and when on the clock the recorder stamps messages with.
struct Kill {
    t_s: f64,
    name: String,
    monotonic_ns: u64,
}

/// The run's recording files in the order the recorder's instances made them: `recording.mcap`, then
/// `recording.1.mcap`, `recording.2.mcap`, ….
fn recording_files(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<(u32, PathBuf)> = rd
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n = match name.strip_prefix("recording.")?.strip_suffix(".mcap")? {
                "" => return None,
                rest => rest.parse().ok()?,
            };
            Some((n, e.path()))
        })
        .chain(Some((0, dir.join("recording.mcap"))).filter(|(_, p)| p.is_file()))
        .collect();
    files.sort();
    files.into_iter().map(|(_, p)| p).collect()
}

/// For each recording file a killed recorder left (every file but the last): the time from its last readable
/// message to the first recorder kill after it, s.
fn lost_before_kills(dir: &Path, recorder_kills_s: &[f64]) -> Vec<f64> {
    let files = recording_files(dir);
    let Some((_, killed)) = files.split_last() else {
        return Vec::new();
    };
    killed
        .iter()
        .filter_map(|f| kino_recorder::read::inspect(f).ok())
        .filter(|r| r.messages > 0)
        .filter_map(|r| {
            recorder_kills_s
                .iter()
                .find(|&&k| k >= r.end_s)
                .map(|k| k - r.end_s)
        })
        .collect()
}

fn recordings(dir: &Path) -> (usize, u64) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return (0, 0);
    };
    rd.flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
        .fold((0, 0), |(n, b), e| {
            (n + 1, b + e.metadata().map(|m| m.len()).unwrap_or(0))
        })
}

/// A run's success: the executive's, and the backend's own final object pose within the success radius (where the
/// backend reported one).
fn succeeded(r: &DemoReport) -> bool {
    r.success
        && r.backend_object_error_m
            .is_none_or(|e| e <= crate::demo::SUCCESS_RADIUS_M)
}

fn figures(reports: &[&DemoReport]) -> LoopFigures {
    let mut f = LoopFigures::default();
    let mut p99s = Vec::new();
    for c in reports.iter().filter_map(|r| r.control.as_ref()) {
        f.ticks += c.ticks;
        f.overruns += c.overruns;
        f.loop_allocations += c.loop_allocations;
        f.wake_p99_us = f.wake_p99_us.max(c.wake_us.p99);
        f.wake_max_us = f.wake_max_us.max(c.wake_us.max);
        p99s.push(c.wake_us.p99);
    }
    p99s.sort_by(f32::total_cmp);
    f.wake_p99_median_us = p99s.get(p99s.len() / 2).copied().unwrap_or(0.0);
    f
}

/// Runs the baseline (optional) and the chaos phase.
pub fn run_chaos(cfg: &ChaosConfig) -> Result<ChaosReport, ChaosError> {
    let layouts: Vec<Layout> = Layouts::new(cfg.seed).take(cfg.tasks.max(1)).collect();
    let mut baseline = Vec::new();
    let total = Arc::new(AtomicU64::new(0));
    let mut planner_kind = String::new();
    let mut runs = Vec::new();
    let mut reports = Vec::new();
    let n = layouts.len();
    for (i, l) in layouts.iter().enumerate() {
        // Each layout without kills just before it with kills: the two runs share the machine's state of the
        // moment (this VM's host stalls come and go over minutes), so their loop figures compare.
        if cfg.baseline {
            let sc = scenario(cfg, *l, "base", i)?;
            let r = run_demo_with(&sc, false, None)
                .map_err(|source| ChaosError::Run { task: i, source })?;
            baseline.push(r);
        }
        let sc = scenario(cfg, *l, "kill", i)?;
        if i == 0 {
            planner_kind = sc.planner.clone();
        }
        kino_rt::paths::create_private_dir(&sc.run_dir).map_err(|source| ChaosError::Run {
            task: i,
            source: DemoError::RunDir {
                dir: sc.run_dir.clone(),
                source,
            },
        })?;
        let table = sc.run_dir.join("processes.json");
        // The kills left, spread over the tasks left.
        let left = cfg
            .kills
            .saturating_sub(total.load(Ordering::Relaxed) as usize);
        let budget = left.div_ceil(n - i);
        let stop = Arc::new(AtomicBool::new(false));
        let log = Arc::new(Mutex::new(Vec::new()));
        let k = {
            let (table, stop, log, total) =
                (table.clone(), stop.clone(), log.clone(), total.clone());
            let (interval, seed) = (cfg.interval_s, cfg.seed.wrapping_add(1 + i as u64));
            std::thread::spawn(move || killer(table, stop, budget, interval, seed, log, total))
        };
        let ran = run_demo_with(&sc, false, Some(&table));
        stop.store(true, Ordering::Relaxed);
        let _ = k.join();
        let r = ran.map_err(|source| ChaosError::Run { task: i, source })?;
        let restarts = read_table(&table)
            .into_iter()
            .filter(|row| row.restarts > 0)
            .map(|row| (row.name, row.restarts))
            .collect();
        let (files, bytes) = recordings(&sc.run_dir);
        let kills = std::mem::take(&mut *log.lock().unwrap_or_else(|e| e.into_inner()));
        let recorder_kills_s: Vec<f64> = kills
            .iter()
            .filter(|k| k.name == "recorder")
            .map(|k| k.monotonic_ns as f64 / 1e9)
            .collect();
        let lost = lost_before_kills(&sc.run_dir, &recorder_kills_s);
        let kills = kills.into_iter().map(|k| (k.t_s, k.name)).collect();
        runs.push(ChaosRun {
            layout: *l,
            kills,
            restarts,
            task_complete: r.task_complete,
            success: succeeded(&r),
            object_error_m: r.object_error_m,
            backend_object_error_m: r.backend_object_error_m,
            resumes: r.resumes,
            fallback_used: r.planner.fallback_used,
            invalid_commands: r.invalid_commands,
            recording_files: files,
            recording_bytes: bytes,
            recording_lost_before_kill_s: lost,
            wall_s: r.wall_s,
            run_dir: sc.run_dir.display().to_string(),
        });
        reports.push(r);
    }
    let mut kills: BTreeMap<String, u64> = BTreeMap::new();
    let mut restarts: BTreeMap<String, u32> = BTreeMap::new();
    for r in &runs {
        for (_, name) in &r.kills {
            *kills.entry(name.clone()).or_default() += 1;
        }
        for (name, n) in &r.restarts {
            *restarts.entry(name.clone()).or_default() += n;
        }
    }
    let chaos = figures(&reports.iter().collect::<Vec<_>>());
    let base = cfg
        .baseline
        .then(|| figures(&baseline.iter().collect::<Vec<_>>()));
    let wake_p99_ratio = base
        .as_ref()
        .filter(|b| b.wake_p99_median_us > 0.0)
        .map(|b| f64::from(chaos.wake_p99_median_us) / f64::from(b.wake_p99_median_us));
    let mut paired: Vec<f64> = reports
        .iter()
        .zip(&baseline)
        .filter_map(|(k, b)| {
            let (k, b) = (k.control.as_ref()?, b.control.as_ref()?);
            (b.wake_us.p99 > 0.0).then(|| f64::from(k.wake_us.p99) / f64::from(b.wake_us.p99))
        })
        .collect();
    let paired_in_order = paired.clone();
    paired.sort_by(f64::total_cmp);
    let paired_median = paired.get(paired.len() / 2).copied();
    Ok(ChaosReport {
        backend: crate::scenario::Backend::of(cfg.mujoco.is_some())
            .name()
            .into(),
        seed: cfg.seed,
        kills_total: kills.values().sum(),
        kills,
        restarts,
        tasks: runs.len(),
        tasks_completed: runs.iter().filter(|r| r.task_complete).count(),
        tasks_successful: runs.iter().filter(|r| r.success).count(),
        baseline_tasks_successful: cfg
            .baseline
            .then(|| baseline.iter().filter(|r| succeeded(r)).count()),
        invalid_commands: runs.iter().filter_map(|r| r.invalid_commands).sum(),
        resumed_mid_task: runs.iter().filter(|r| r.resumes > 0).count(),
        planner: planner_kind,
        runs_with_fallback: runs.iter().filter(|r| r.fallback_used).count(),
        recording_lost_before_kill_max_s: runs
            .iter()
            .flat_map(|r| r.recording_lost_before_kill_s.iter().copied())
            .reduce(f64::max),
        loop_figures: LoopComparison {
            chaos,
            baseline: base,
            wake_p99_ratio,
            wake_p99_ratio_paired_median: paired_median,
            wake_p99_ratio_paired: paired_in_order,
        },
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_runs_recording_files_come_in_the_order_its_recorder_instances_made_them() {
        let dir = std::env::temp_dir().join(format!("kino-chaos-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for n in [
            "recording.10.mcap",
            "recording.2.mcap",
            "recording.mcap",
            "recording.1.mcap",
        ] {
            std::fs::write(dir.join(n), b"").unwrap();
        }
        // Not a recorder's file.
        std::fs::write(dir.join("recording.x.mcap"), b"").unwrap();
        std::fs::write(dir.join("demo.gif"), b"").unwrap();
        let names: Vec<String> = recording_files(&dir)
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "recording.mcap",
                "recording.1.mcap",
                "recording.2.mcap",
                "recording.10.mcap"
            ]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
