//! `kino bench estimator`: the base-state estimator against MuJoCo's ground truth on a walk (vx 0.5 m/s for
//! 10 s, a turn, a stop) with simulated MEMS IMU and encoder noise (`kino_benchmarks::estimator`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use kino_benchmarks::estimator::{run, ContactSource, EstimatorBenchConfig};
use kino_rt::shared_dir;

use crate::output::print;

#[derive(clap::Args)]
pub struct EstimatorArgs {
    /// Seed of the simulated sensors' noise and biases.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// CPU to pin the run to.
    #[arg(long, default_value_t = 1)]
    cpu: usize,
    /// Where contact comes from: the estimator's kinematic detection, or MuJoCo's contacts (a diagnostic).
    #[arg(long, value_enum, default_value = "kinematic")]
    contact: ContactSource,
    /// Include every sample (truth and estimate) in the JSON.
    #[arg(long)]
    trace: bool,
    /// The 29-DoF G1 MJCF (default: <shared>/robots/g1/g1_mjlab_nomesh.xml).
    #[arg(long)]
    robot: Option<PathBuf>,
}

pub fn run_bench(a: EstimatorArgs, json: bool) -> Result<()> {
    let robot = a
        .robot
        .unwrap_or_else(|| shared_dir().join("robots/g1/g1_mjlab_nomesh.xml"));
    let mut cfg = EstimatorBenchConfig::g1_walk(robot, a.seed).context("setting up the walk")?;
    cfg.cpu = Some(a.cpu);
    cfg.contact = a.contact;
    cfg.trace = a.trace;
    let r = run(&cfg).context("running the walk")?;
    if json {
        return print(&r, true);
    }
    println!(
        "estimator on a {:.0} s MuJoCo walk ({:.2} m, seed {}, contact {:?}{}):",
        r.sim_seconds,
        r.distance_m,
        r.seed,
        r.contact_source,
        if r.fell { ", FELL" } else { "" }
    );
    println!(
        "  base velocity RMSE {:.4} m/s (goal ≤ {}), position drift {:.3} m = {:.2} % of the distance (goal ≤ {} %)",
        r.vel_rmse_mps, r.goal_vel_rmse_mps, r.pos_drift_m, r.pos_drift_pct, r.goal_pos_drift_pct
    );
    println!(
        "  yaw drift {:+.2} °/min (the IMU's own), update p50 {:.1} µs p99 {:.1} µs (goal ≤ {} µs)",
        r.yaw_drift_deg_per_min, r.update_p50_us, r.update_p99_us, r.goal_update_p99_us
    );
    Ok(())
}
