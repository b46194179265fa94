//! `kino bench loop | ipc | isolation | planner`.

use anyhow::Result;
use kino_benchmarks::planner::EndToEnd;
use kino_benchmarks::{control_loop, ipc, isolation, planner};
use kino_launch::scenario::{Backend, Object};
use kino_vlm_gateway::testserver::Protocol;

use crate::output::{kino_exe, print};

#[derive(clap::Args)]
pub struct LoopArgs {
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
}

#[derive(clap::Args)]
pub struct IpcArgs {
    #[arg(long, default_value_t = 20000)]
    pub round_trips: usize,
}

#[derive(clap::Args)]
pub struct IsolationArgs {
    /// Length of each phase, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Interleaved rounds of (baseline, fault); the median ratio is reported.
    #[arg(long, default_value_t = 5)]
    pub rounds: usize,
}

#[derive(clap::Args)]
pub struct PlannerArgs {
    /// Requests per protocol.
    #[arg(long, default_value_t = 200)]
    pub requests: usize,
    /// Also run `kino demo` twice through a local protocol-faithful VLM server — once answering at once, once
    /// hanging for `--stall-s` from its `--stall-at`-th request — and compare the control loop's statistics
    /// (`--stall-s 0`: the first run only).
    #[arg(long)]
    pub end_to_end: bool,
    #[arg(long, default_value_t = 30.0)]
    pub stall_s: f64,
    #[arg(long, default_value_t = 3)]
    pub stall_at: usize,
    /// Protocol of the end-to-end server.
    #[arg(long, value_enum, default_value_t = Protocol::Ollama)]
    pub protocol: Protocol,
    #[arg(long, value_enum, default_value_t = Object::Box)]
    pub object: Object,
    /// Backend of the end-to-end demos: the kinematic plant, or MuJoCo physics.
    #[arg(long, value_enum, default_value_t = Backend::Kinematic)]
    pub sim: Backend,
}

pub fn bench_loop(a: LoopArgs, json: bool) -> Result<()> {
    print(&control_loop::bench_loop(a.seconds)?, json)
}

pub fn bench_ipc(a: IpcArgs, json: bool) -> Result<()> {
    print(&ipc::bench_ipc(a.round_trips)?, json)
}

pub fn bench_isolation(a: IsolationArgs, json: bool) -> Result<()> {
    print(
        &isolation::bench_isolation(&kino_exe()?, a.seconds, a.rounds)?,
        json,
    )
}

pub fn bench_planner(a: PlannerArgs, json: bool) -> Result<()> {
    let e2e = a.end_to_end.then_some(EndToEnd {
        stall_s: a.stall_s,
        stall_at: a.stall_at,
        protocol: a.protocol,
        object: a.object,
        sim: a.sim,
    });
    print(
        &planner::bench_planner(&kino_exe()?, a.requests, e2e)?,
        json,
    )
}
