//! `kino bench …`: every benchmark prints one JSON object with --json. Each variant delegates to its area.
use clap::Subcommand;

#[derive(Subcommand)]
pub enum Bench {
    /// Control loop + kinematic plant: wake latency, compute time, overruns, allocations, context switches.
    Loop(super::up::BenchLoopArgs),
    /// Round trip of a 1 KiB message: typed bus vs raw iceoryx2 vs Unix socket.
    Ipc(super::up::BenchIpcArgs),
    /// Loop statistics without and with misbehaving neighbours.
    Isolation(super::up::BenchIsolationArgs),
    /// Policy step latency next to onnxruntime.
    Policy(super::policy::BenchArgs),
    /// Lockstep physics steps per second with the policy in the loop.
    Sim(super::sim::BenchArgs),
    /// IK timing (DLS, QP) next to mink.
    Retarget(super::retarget::BenchArgs),
    /// Plan + sample + select timing next to an independent Dubins implementation.
    Path(super::path::BenchArgs),
    /// Keyframe extraction throughput.
    Keyframes(super::keyframes::BenchArgs),
    /// Gateway overhead per request and executive decision latency.
    Planner(super::demo::BenchPlannerArgs),
    /// Recorder throughput and its effect on the loop.
    Recorder(super::record::BenchArgs),
    /// LowState → LowCmd latency through the G1 bridge.
    Bridge(super::bridge::BenchArgs),
}

pub fn run(b: Bench) -> anyhow::Result<()> {
    match b {
        Bench::Loop(a) => super::up::bench_loop(a),
        Bench::Ipc(a) => super::up::bench_ipc(a),
        Bench::Isolation(a) => super::up::bench_isolation(a),
        Bench::Policy(a) => super::policy::bench(a),
        Bench::Sim(a) => super::sim::bench(a),
        Bench::Retarget(a) => super::retarget::bench(a),
        Bench::Path(a) => super::path::bench(a),
        Bench::Keyframes(a) => super::keyframes::bench(a),
        Bench::Planner(a) => super::demo::bench_planner(a),
        Bench::Recorder(a) => super::record::bench(a),
        Bench::Bridge(a) => super::bridge::bench(a),
    }
}
