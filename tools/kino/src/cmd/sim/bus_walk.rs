//! `kino sim bus-walk`: the `sim` process (MuJoCo backend) driven by the `control` process over the bus
//! (`kino_launch::bus_walk`), optionally with the fault helpers (`kino_benchmarks::fault`) beside it.

use std::path::PathBuf;

use anyhow::Context;
use kino_launch::bus_walk::{bus_walk, BusWalk, Neighbours};

use crate::output::{kino_exe, print};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    files: super::ModelArgs,
    /// Policy ONNX file.
    #[arg(long)]
    policy: PathBuf,
    /// Policy contract JSON (e.g. weights/unitree_g1_walking.json).
    #[arg(long)]
    meta: PathBuf,
    /// Goal root pose x,y,yaw (m, m, rad; world frame).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    goal: Vec<f64>,
    /// Simulated seconds (stand-up included).
    #[arg(long)]
    seconds: f64,
    /// sim and control in lockstep (deterministic, as fast as the CPU allows); default: both in real time.
    #[arg(long)]
    lockstep: bool,
    /// Control configuration (default: runtime/sim_mujoco/scenes/control_sim.toml, a short stand-up for a robot
    /// that starts on its feet).
    #[arg(long)]
    control_config: Option<PathBuf>,
    /// Held-joint gains for control (`control --held-gains`), e.g. `waist=/15` for the 29-DoF MJCF.
    #[arg(long)]
    held_gains: Option<String>,
    /// Run the fault helpers (flood, CPU hog, a bus client killed every 200 ms) during the walk.
    #[arg(long)]
    faults: bool,
}

pub fn run(a: Args, json: bool) -> anyhow::Result<()> {
    let goal: [f64; 3] = a
        .goal
        .as_slice()
        .try_into()
        .context("--goal takes x,y,yaw")?;
    let walk = BusWalk {
        model: a.files.model,
        robot: a.files.robot,
        robot_config: a.files.robot_config,
        policy: a.policy,
        contract: a.meta,
        goal,
        seconds: a.seconds,
        lockstep: a.lockstep,
        control_config: a.control_config,
        held_gains: a.held_gains,
    };
    let neighbours: Option<Neighbours> = if a.faults {
        let kino = kino_exe()?;
        Some(Box::new(move |root: String, secs: f64| {
            kino_benchmarks::fault::run_fault_helpers(&kino, &root, secs)
                .map_err(|e| format!("{e:#}"))
        }))
    } else {
        None
    };
    print(&bus_walk(&walk, neighbours)?, json)
}
