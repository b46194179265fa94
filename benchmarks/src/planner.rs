//! `kino bench planner`: gateway overhead per request for both protocols, the executive's
//! decision latency with the built-in planner on a recorded context, and (`--end-to-end`) `kino demo` through a
//! local protocol-faithful VLM server, without and with a hang.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use kino_executive::{BuiltinPlanner, Planner, PlannerContext};
use kino_keyframes::library::Library;
use kino_launch::demo::demo_subprocess;
use kino_launch::report::{DemoControl, DemoPlanner, DemoReport};
use kino_launch::scenario::{Backend, Object};
use kino_vlm_gateway::testserver::{MockConfig, MockServer, ObservedRequest, Policy, Protocol};
use serde::Serialize;

use crate::gateway::{bench_overhead, BenchConfig, BenchReport};
use crate::stats::Spread;

/// What the end-to-end part runs.
#[derive(Debug, Clone, Copy)]
pub struct EndToEnd {
    pub stall_s: f64,
    pub stall_at: usize,
    pub protocol: Protocol,
    pub object: Object,
    /// The demo's backend: the kinematic plant, or MuJoCo physics (the 29-DoF G1 with the whole-body controller).
    pub sim: Backend,
}

/// `kino bench planner --json`.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerBench {
    pub gateway_ollama: BenchReport,
    pub gateway_openai: BenchReport,
    pub executive_decision_us: Spread,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_to_end: Option<EndToEndReport>,
}

/// Runs the benchmark; `kino` is the CLI binary the end-to-end part runs the demo with.
pub fn bench_planner(kino: &Path, requests: usize, e2e: Option<EndToEnd>) -> Result<PlannerBench> {
    let gateway = |protocol, name: &str| {
        let cfg = BenchConfig {
            requests,
            protocol,
            ..Default::default()
        };
        bench_overhead(&cfg).map_err(|e| anyhow::anyhow!("{name}: {e}"))
    };
    let gateway_ollama = gateway(Protocol::Ollama, "ollama")?;
    let gateway_openai = gateway(Protocol::OpenAi, "openai")?;
    // Executive decision latency: the built-in planner's choice on the embedded library.
    let lib = Library::embedded_g1();
    let mut p = BuiltinPlanner::new(&lib, kino_keyframes::library::Task::Box)?;
    let ctx = PlannerContext {
        previous_succeeded: true,
        ..Default::default()
    };
    let mut t = Vec::with_capacity(10_000);
    for _ in 0..10_000 {
        let t0 = Instant::now();
        let c = p.next("pick up the box", &ctx)?;
        t.push(t0.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(c);
        p.reset();
    }
    let end_to_end = e2e.map(|e| bench_end_to_end(kino, &e)).transpose()?;
    Ok(PlannerBench {
        gateway_ollama,
        gateway_openai,
        executive_decision_us: Spread::of(&mut t),
        end_to_end,
    })
}

/// Runs `kino demo --json` with a local test server standing in for the VLM; returns the demo's summary and the
/// requests the server saw.
pub fn demo_through_mock(
    kino: &Path,
    policy: Policy,
    protocol: Protocol,
    object: Object,
    sim: Backend,
    tag: &str,
) -> Result<(DemoReport, Vec<ObservedRequest>)> {
    let mut cfg = MockConfig::new(protocol, policy);
    // Ollama's `think: false` is part of every request the gateway builds; the OpenAI-compatible servers' switches
    // (`chat_template_kwargs`, `reasoning_effort`) are server-specific extras, off by default.
    cfg.require_thinking_off = protocol == Protocol::Ollama;
    let server = MockServer::start(cfg).context("starting the local VLM test server")?;
    let run_dir = std::env::temp_dir().join(format!("kino-bench-e2e-{tag}-{}", std::process::id()));
    let args = [
        "--object".to_string(),
        object.name().into(),
        "--planner".into(),
        server.planner_spec("mock-vlm"),
        "--sim".into(),
        sim.name().into(),
        "--no-record".into(),
    ];
    let v = demo_subprocess(kino, &args, &run_dir).with_context(|| format!("kino demo ({tag})"))?;
    Ok((v, server.requests()))
}

/// Damping entries after the stand-up, by cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DampingAfterStandUp {
    pub state_stale: usize,
    pub other: usize,
}

/// The longest time one goal stayed the control loop's goal, and how often the loop entered damping after it had
/// stood up — for a stale robot state (this VM's scheduling stalls) and for any other reason.
pub fn timeline_facts(v: &DemoReport) -> (f64, DampingAfterStandUp) {
    let tl = v
        .control
        .as_ref()
        .and_then(|c| c.timeline.as_deref())
        .unwrap_or(&[]);
    let mut changes: Vec<(f64, u64)> = Vec::new();
    let mut stood = false;
    let mut damping = DampingAfterStandUp::default();
    for e in tl {
        if changes.last().map(|c| c.1) != Some(e.1) {
            changes.push((e.0, e.1));
        }
        if e.2 == "HoldPose" || e.2 == "Policy" {
            stood = true;
        } else if e.2 == "Damping" && stood {
            if e.3 == "state_stale" {
                damping.state_stale += 1;
            } else {
                damping.other += 1;
            }
        }
    }
    let mut longest: f64 = 0.0;
    for (i, (t, g)) in changes.iter().enumerate() {
        let until = changes.get(i + 1).map(|c| c.0).unwrap_or(v.wall_s);
        if *g != 0 {
            longest = longest.max(until - t);
        }
    }
    (longest, damping)
}

/// One demo run of the end-to-end benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub success: bool,
    pub task_complete: bool,
    pub object_error_m: Option<f64>,
    pub wall_s: f64,
    pub planner: DemoPlanner,
    pub control: Option<DemoControl>,
    pub longest_goal_hold_s: f64,
    pub damping_after_stand_up: DampingAfterStandUp,
    pub server_requests: usize,
    pub requests_with_shape_errors: usize,
}

fn run_summary(v: &DemoReport, requests: &[ObservedRequest]) -> RunSummary {
    let (hold, damping) = timeline_facts(v);
    RunSummary {
        success: v.success,
        task_complete: v.task_complete,
        object_error_m: v.object_error_m,
        wall_s: v.wall_s,
        planner: v.planner.clone(),
        control: v.control.clone().map(|c| DemoControl {
            timeline: None,
            ..c
        }),
        longest_goal_hold_s: hold,
        damping_after_stand_up: damping,
        server_requests: requests.iter().filter(|r| !r.preload).count(),
        requests_with_shape_errors: requests
            .iter()
            .filter(|r| !r.shape_errors.is_empty())
            .count(),
    }
}

/// Overruns per tick without and with the stall.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PerTick {
    pub without: f64,
    pub with: f64,
}

/// The loop's figures with the stall over those without it (null where a figure is missing).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ratios {
    pub wake_p50: Option<f64>,
    pub wake_p99: Option<f64>,
    pub compute_p50: Option<f64>,
    pub compute_p99: Option<f64>,
    pub overruns_per_tick: PerTick,
}

/// The `end_to_end` member.
#[derive(Debug, Clone, Serialize)]
pub struct EndToEndReport {
    pub protocol: &'static str,
    /// The backend the demos ran on: `kinematic` or `mujoco`.
    pub sim: &'static str,
    pub object: &'static str,
    pub stall_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stall_at_request: Option<usize>,
    pub without_stall: RunSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub with_stall: Option<RunSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_with_to_without: Option<Ratios>,
}

fn protocol_name(p: Protocol) -> &'static str {
    match p {
        Protocol::Ollama => "ollama",
        Protocol::OpenAi => "openai",
    }
}

/// The demo through a local VLM server, without and with a hang of `stall_s`, and the ratios of the loop's figures.
fn bench_end_to_end(kino: &Path, e: &EndToEnd) -> Result<EndToEndReport> {
    let lib = Library::embedded_g1();
    // The server's "model" answers the task's stages in order, moving on when the context reports success.
    let steps = BuiltinPlanner::new(&lib, e.object.task())?.steps().to_vec();
    let (base, base_req) = demo_through_mock(
        kino,
        Policy::sequence(steps.clone()),
        e.protocol,
        e.object,
        e.sim,
        "base",
    )?;
    let mut out = EndToEndReport {
        protocol: protocol_name(e.protocol),
        sim: e.sim.name(),
        object: e.object.name(),
        stall_s: e.stall_s.max(0.0),
        stall_at_request: None,
        without_stall: run_summary(&base, &base_req),
        with_stall: None,
        ratio_with_to_without: None,
    };
    if e.stall_s <= 0.0 {
        return Ok(out);
    }
    let stalling = Policy::stalling(
        Policy::sequence(steps),
        e.stall_at,
        Duration::from_secs_f64(e.stall_s),
    );
    let (stall, stall_req) =
        demo_through_mock(kino, stalling, e.protocol, e.object, e.sim, "stall")?;
    let ratio = |f: fn(&DemoControl) -> f32| match (&stall.control, &base.control) {
        (Some(x), Some(y)) if f(y) > 0.0 => Some(f64::from(f(x)) / f64::from(f(y))),
        _ => None,
    };
    let per_tick = |v: &DemoReport| {
        v.control
            .as_ref()
            .map_or(0.0, |c| c.overruns as f64 / (c.ticks as f64).max(1.0))
    };
    out.stall_at_request = Some(e.stall_at);
    out.with_stall = Some(run_summary(&stall, &stall_req));
    out.ratio_with_to_without = Some(Ratios {
        wake_p50: ratio(|c| c.wake_us.p50),
        wake_p99: ratio(|c| c.wake_us.p99),
        compute_p50: ratio(|c| c.compute_us.p50),
        compute_p99: ratio(|c| c.compute_us.p99),
        overruns_per_tick: PerTick {
            without: per_tick(&base),
            with: per_tick(&stall),
        },
    });
    Ok(out)
}
