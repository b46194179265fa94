//! The clap definitions of the top level: one global `--json` flag and the subcommands. Each subcommand's own
//! arguments live with its module under `cmd/`.

use clap::{Parser, Subcommand};

use crate::cmd;

#[derive(Parser)]
#[command(
    name = "kino",
    version,
    about = "KINO-RT: keyframe-driven humanoid runtime for the Unitree G1"
)]
pub struct Cli {
    /// Print one JSON object (where a command prints a result).
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Supervisor: start the process set of a launch file, restart crashed services, clean shutdown.
    Up(cmd::up::Args),
    /// Run a whole task on the microkernel (default: the G1 in MuJoCo physics, box pick-and-place).
    Demo(cmd::demo::Args),
    /// Many randomized trials of the task, with the paper's success table.
    Eval(cmd::eval::Args),
    /// Tasks while a seeded killer sends SIGKILL to non-control processes; against the same tasks without.
    Chaos(cmd::chaos::Args),
    /// Benchmarks that print their figures (all with --json).
    #[command(subcommand)]
    Bench(cmd::bench::Bench),
    /// Policies: check a policy's contract, run it on a CSV of observations.
    #[command(subcommand)]
    Policy(cmd::policy::PolicyCmd),
    /// The host's real-time readiness (`kino rt check`).
    #[command(subcommand)]
    Rt(cmd::rt::RtCmd),
    /// MuJoCo sim-to-sim.
    #[command(subcommand)]
    Sim(cmd::sim::SimCmd),
    /// Retarget a library keyframe to an observed object.
    Retarget(cmd::retarget::Args),
    /// Path planner: plan and plot arcs / Dubins paths.
    #[command(subcommand)]
    Path(cmd::path::PathCmd),
    /// Keyframe extraction, library checks and the authoring of the shipped library.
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
    FaultHelper(cmd::fault::Args),
}
