//! `kino chaos`: tasks under a seeded SIGKILL of non-control processes (`kino_launch::chaos`), with the same
//! layouts run first without kills.

use anyhow::{bail, Result};
use std::sync::{Arc, Mutex};

use kino_executive::BuiltinPlanner;
use kino_keyframes::library::{Library, Task};
use kino_launch::chaos::{run_chaos, ChaosConfig, ChaosReport, PlannerFactory};
use kino_launch::scenario::{Backend, MujocoFiles, MujocoRobot};
use kino_vlm_gateway::testserver::{MockConfig, MockServer, Policy, Protocol};

use crate::output::print;

#[derive(clap::Args)]
pub struct Args {
    /// Robot backend: kinematic (the fast plant) or mujoco (the 29-DoF G1 in physics, in real time).
    #[arg(long, value_enum, default_value_t = Backend::Kinematic)]
    pub sim: Backend,
    /// MuJoCo: step physics in lockstep with control instead of in real time. Lockstep runs a task in a few
    /// seconds of wall time (few kills land in it) and control waits on the simulator, not on its timer, so it
    /// measures no wake latency; real time is the robot's pace, with control on its own 500 Hz timer.
    #[arg(long)]
    pub lockstep: bool,
    /// Tasks (random layouts of `kino eval`, from --seed).
    #[arg(long, default_value_t = 3)]
    pub tasks: usize,
    /// SIGKILLs over the whole chaos phase (executive, retarget, path planner, recorder, VLM gateway).
    #[arg(long, default_value_t = 20)]
    pub kills: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Shortest and longest interval between two kills, s.
    #[arg(long, value_delimiter = ',', default_values_t = [0.3, 3.0])]
    pub interval_s: Vec<f64>,
    /// Task timeout, s (robot time with --lockstep).
    #[arg(long, default_value_t = 300.0)]
    pub timeout_s: f64,
    /// Skip the run without kills (no baseline for the loop figures).
    #[arg(long)]
    pub no_baseline: bool,
    /// Each task's run directory (logs, journal, recordings) goes below this.
    #[arg(long, default_value = "runs")]
    pub out_dir: std::path::PathBuf,
    /// Plan with a VLM through the vlm_gateway process (which the killer may pick too): a local test server
    /// speaking Ollama's /api/chat stands in for the model, one per run, answering the task's stages in order.
    #[arg(long)]
    pub vlm_mock: bool,
}

pub fn run(a: Args, json: bool) -> Result<()> {
    if a.interval_s.len() != 2 || !(0.0 < a.interval_s[0] && a.interval_s[0] <= a.interval_s[1]) {
        bail!("--interval-s takes MIN,MAX with 0 < MIN <= MAX");
    }
    let mujoco = match a.sim {
        Backend::Kinematic => None,
        Backend::Mujoco => Some(MujocoFiles::resolve(
            MujocoRobot::G1Wbc,
            None,
            None,
            None,
            None,
        )?),
    };
    let cfg = ChaosConfig {
        tasks: a.tasks,
        kills: a.kills,
        seed: a.seed,
        lockstep: mujoco.is_some() && a.lockstep,
        mujoco,
        interval_s: (a.interval_s[0], a.interval_s[1]),
        timeout_s: a.timeout_s,
        out_dir: a.out_dir,
        baseline: !a.no_baseline,
        planner: a.vlm_mock.then(mock_vlm).transpose()?,
    };
    let r = run_chaos(&cfg)?;
    if json {
        return print(&r, true);
    }
    print_table(&r);
    Ok(())
}

/// A fresh local test server per run (a run's server follows its own task from the first stage); the servers
/// live as long as the process.
fn mock_vlm() -> Result<PlannerFactory> {
    let lib = Library::embedded_g1();
    let steps = BuiltinPlanner::new(&lib, Task::Box)?.steps().to_vec();
    let servers = Arc::new(Mutex::new(Vec::<MockServer>::new()));
    Ok(PlannerFactory(Arc::new(move |_root: &str| {
        let mut cfg = MockConfig::new(Protocol::Ollama, Policy::sequence(steps.clone()));
        cfg.require_thinking_off = true;
        let server = MockServer::start(cfg).map_err(|e| format!("local VLM test server: {e}"))?;
        let spec = server.planner_spec("mock-vlm");
        servers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(server);
        Ok(spec)
    })))
}

fn print_table(r: &ChaosReport) {
    println!(
        "{:>4} {:>6} {:>6} {:>8} {:>8} {:>7}  kills",
        "task", "done", "ok", "obj_err", "resumed", "wall_s"
    );
    for (i, run) in r.runs.iter().enumerate() {
        let kills: Vec<&str> = run.kills.iter().map(|k| k.1.as_str()).collect();
        println!(
            "{:>4} {:>6} {:>6} {:>8} {:>8} {:>7.1}  {}",
            i,
            run.task_complete,
            run.success,
            run.object_error_m
                .map(|e| format!("{e:.3}"))
                .unwrap_or("-".into()),
            run.resumes,
            run.wall_s,
            kills.join(" ")
        );
    }
    println!();
    println!(
        "planner {} (fell back to the built-in planner in {} run(s))",
        r.planner, r.runs_with_fallback
    );
    println!(
        "kills {} {:?}; restarts {:?}",
        r.kills_total, r.kills, r.restarts
    );
    println!(
        "tasks {} completed {} successful {} (without kills: {}); invalid commands {}; resumed mid-task in {} run(s)",
        r.tasks,
        r.tasks_completed,
        r.tasks_successful,
        r.baseline_tasks_successful
            .map(|n| n.to_string())
            .unwrap_or("-".into()),
        r.invalid_commands,
        r.resumed_mid_task
    );
    if let Some(lost) = r.recording_lost_before_kill_max_s {
        println!(
            "recordings: at most {:.2} s before a recorder's kill missing from its file (the recorder closes a chunk every 0.5 s)",
            lost
        );
    }
    let l = &r.loop_figures;
    println!(
        "control loop with kills: {} ticks, {} overruns, {} allocations, wake p99 median {:.0} µs (max p99 {:.0}, max {:.0})",
        l.chaos.ticks, l.chaos.overruns, l.chaos.loop_allocations, l.chaos.wake_p99_median_us, l.chaos.wake_p99_us, l.chaos.wake_max_us
    );
    if let Some(b) = &l.baseline {
        println!(
            "control loop without:    {} ticks, {} overruns, {} allocations, wake p99 median {:.0} µs; ratio {}, \
             median of the layouts' ratios {} ({})",
            b.ticks,
            b.overruns,
            b.loop_allocations,
            b.wake_p99_median_us,
            l.wake_p99_ratio
                .map(|x| format!("{x:.2}"))
                .unwrap_or("-".into()),
            l.wake_p99_ratio_paired_median
                .map(|x| format!("{x:.2}"))
                .unwrap_or("-".into()),
            l.wake_p99_ratio_paired
                .iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
}
