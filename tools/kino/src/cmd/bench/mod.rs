//! `kino bench …`: every benchmark prints one JSON object with --json. The harnesses live in
//! `kino_benchmarks`; these modules parse, call and print.

mod core;
mod estimator;
mod foxglove;
mod recorder;
mod runtime;
mod services;

use clap::Subcommand;

#[derive(Subcommand)]
pub enum Bench {
    /// Control loop + kinematic plant: wake latency, compute time, overruns, allocations, context switches.
    Loop(core::LoopArgs),
    /// Round trip of a 1 KiB message: typed bus vs raw iceoryx2 vs Unix socket.
    Ipc(core::IpcArgs),
    /// Loop statistics without and with misbehaving neighbours.
    Isolation(core::IsolationArgs),
    /// Policy step latency next to onnxruntime.
    Policy(runtime::PolicyArgs),
    /// Lockstep physics steps per second with the policy in the loop.
    Sim(runtime::SimArgs),
    /// Base-state estimator against MuJoCo's ground truth: velocity RMSE, drift, yaw drift, update time.
    Estimator(estimator::EstimatorArgs),
    /// Whole-body keyframe controller: compute per tick while it picks up the box in MuJoCo, allocations.
    Wbc(runtime::WbcArgs),
    /// The box's pose from its AprilTags in rendered 640×480 views (1–2.5 m, ±45°) against MuJoCo's, and the
    /// detector's frames per second on one core.
    Perception(runtime::PerceptionArgs),
    /// IK timing (DLS, QP) next to mink.
    Retarget(services::RetargetArgs),
    /// Plan + sample + select timing next to an independent Dubins implementation.
    Path(services::PathArgs),
    /// Keyframe extraction throughput.
    Keyframes(services::KeyframesArgs),
    /// Gateway overhead per request and executive decision latency.
    Planner(core::PlannerArgs),
    /// Recorder throughput and its effect on the loop.
    Recorder(recorder::Args),
    /// LowState → LowCmd latency through the G1 bridge.
    Bridge(services::BridgeArgs),
    /// The live Foxglove view: messages and bytes served, the loop's p99 with a reading and a stalled client.
    Foxglove(foxglove::Args),
}

pub fn run(b: Bench, json: bool) -> anyhow::Result<()> {
    match b {
        Bench::Loop(a) => core::bench_loop(a, json),
        Bench::Ipc(a) => core::bench_ipc(a, json),
        Bench::Isolation(a) => core::bench_isolation(a, json),
        Bench::Policy(a) => runtime::policy(a, json),
        Bench::Sim(a) => runtime::sim(a, json),
        Bench::Wbc(a) => runtime::wbc(a, json),
        Bench::Perception(a) => runtime::perception(a, json),
        Bench::Estimator(a) => estimator::run_bench(a, json),
        Bench::Retarget(a) => services::retarget(a, json),
        Bench::Path(a) => services::path(a, json),
        Bench::Keyframes(a) => services::keyframes(a, json),
        Bench::Planner(a) => core::bench_planner(a, json),
        Bench::Recorder(a) => recorder::run(a, json),
        Bench::Bridge(a) => services::bridge(a, json),
        Bench::Foxglove(a) => foxglove::run(a, json),
    }
}
