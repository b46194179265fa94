//! `kino`: the one command-line entry point of KINO-RT.
//!
//! Each area of the runtime owns one module under `cmd/`; this file only dispatches. The heavy lifting
//! lives in the libraries, so the same code runs from tests, benchmarks and processes.

use clap::{Parser, Subcommand};

mod cmd;
mod supervisor;

#[derive(Parser)]
#[command(
    name = "kino",
    version,
    about = "KINO-RT: keyframe-driven humanoid runtime for the Unitree G1"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Supervisor: start the process set of a launch file, restart crashed services, clean shutdown.
    Up(cmd::up::Args),
    /// Run a whole task on the microkernel (default: box pick-and-place on the kinematic plant).
    Demo(cmd::demo::DemoArgs),
    /// Many randomized trials of the task, with the paper's success table.
    Eval(cmd::demo::EvalArgs),
    /// Benchmarks that print their figures (all with --json).
    #[command(subcommand)]
    Bench(cmd::bench::Bench),
    /// Policies: check a policy's contract, run it on a CSV of observations.
    #[command(subcommand)]
    Policy(cmd::policy::PolicyCmd),
    /// MuJoCo sim-to-sim.
    #[command(subcommand)]
    Sim(cmd::sim::SimCmd),
    /// Retarget a library keyframe to an observed object.
    Retarget(cmd::retarget::Args),
    /// Path planner: plan and plot arcs / Dubins paths.
    #[command(subcommand)]
    Path(cmd::path::PathCmd),
    /// Keyframe extraction and library checks.
    #[command(subcommand)]
    Keyframes(cmd::keyframes::KeyframesCmd),
    /// Inspect (and recover) an MCAP recording.
    Inspect(cmd::record::InspectArgs),
    /// Re-publish a recording on the bus.
    Replay(cmd::record::ReplayArgs),
    /// Plot a numeric field of a recorded topic.
    Plot(cmd::record::PlotArgs),
    /// A misbehaving bus neighbour for the isolation benchmark and tests (churn, flood, hog).
    #[command(hide = true)]
    FaultHelper(cmd::up::FaultHelperArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Up(a) => cmd::up::run(a),
        Command::Demo(a) => cmd::demo::run_demo(a),
        Command::Eval(a) => cmd::demo::run_eval(a),
        Command::Bench(b) => cmd::bench::run(b),
        Command::Policy(c) => cmd::policy::run(c),
        Command::Sim(c) => cmd::sim::run(c),
        Command::Retarget(a) => cmd::retarget::run(a),
        Command::Path(c) => cmd::path::run(c),
        Command::Keyframes(c) => cmd::keyframes::run(c),
        Command::Inspect(a) => cmd::record::inspect(a),
        Command::Replay(a) => cmd::record::replay(a),
        Command::Plot(a) => cmd::record::plot(a),
        Command::FaultHelper(a) => cmd::up::fault_helper(a),
    }
}
