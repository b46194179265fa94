//! `kino bench foxglove`: interleaved rounds of three loop phases (control + kinematic plant, [`loop_run`], each on
//! a private root): **none** (no bridge), **reading** (the `foxglove_bridge` process and one client that reads
//! every channel), **stalled** (the bridge and one client that subscribes to every channel and never reads).
//! Figures: messages and bytes per second served to the reading client, the loop's p99 wake latency with the
//! reading and with the stalled client over the one without (median of the rounds against [`GOAL_P99_RATIO`]),
//! and what the stalled client's outbox dropped. Every phase has the same synthetic camera on the bus
//! ([`CAMERA`], the MuJoCo backend's largest frame; the kinematic plant renders none), so the phases differ only
//! by the bridge and its client, and the images are what fills the stalled client's queue. On a noisy host the
//! ratio mostly measures the host: compare repeated runs.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use kino_foxglove::client::FoxgloveClient;
use kino_foxglove::feed::camera_feed;
use kino_launch::child::unique_root;
use kino_launch::foxglove::BridgeChild;
use serde::Serialize;

use crate::stats::median;

use crate::control_loop::loop_run;
use crate::recorder::LoopFigures;

/// The goal: the loop's p99 with a client (reading or stalled) at most 5 % above the one without.
pub const GOAL_P99_RATIO: f64 = 1.05;

/// The synthetic camera of every phase: width, height, frames per second (the bridge serves 5 of them).
pub const CAMERA: (u32, u32, f64) = (640, 480, 30.0);

/// Runs `f` with the synthetic camera publishing on `root`.
fn with_camera<T>(root: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let stop = Arc::new(AtomicBool::new(false));
    let (w, h, hz) = CAMERA;
    let feed = camera_feed(
        root,
        ipc_schemas::camera_id::THIRD_PERSON,
        w,
        h,
        hz,
        stop.clone(),
    )
    .context("starting the camera feed")?;
    let out = f();
    stop.store(true, Ordering::Relaxed);
    let frames = feed
        .join()
        .map_err(|_| anyhow::anyhow!("the camera feed panicked"))?
        .context("the camera feed")?;
    anyhow::ensure!(frames > 0, "the camera feed published nothing");
    out
}

/// What the reading client got in one phase.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Served {
    pub seconds: f64,
    /// Messages on the subscriptions, and every WebSocket message's bytes.
    pub messages: u64,
    pub bytes: u64,
    pub messages_per_s: f64,
    pub bytes_per_s: f64,
}

/// One round's figures.
#[derive(Debug, Clone, Serialize)]
pub struct Round {
    /// none, reading, stalled.
    pub p99_us: [u64; 3],
    pub p50_us: [u64; 3],
    pub overruns: [u64; 3],
    pub allocations: [u64; 3],
    pub reading_p99_ratio: f64,
    pub stalled_p99_ratio: f64,
    pub served: Served,
    /// Data frames the stalled client's outbox dropped.
    pub stalled_frames_dropped: u64,
}

/// Which goals were met.
#[derive(Debug, Clone, Serialize)]
pub struct GoalMet {
    pub no_loop_allocations: bool,
    pub reading_p99_ratio: bool,
    pub stalled_p99_ratio: bool,
}

/// `kino bench foxglove --json`.
#[derive(Debug, Clone, Serialize)]
pub struct FoxgloveBench {
    pub loop_seconds: f64,
    pub rounds: Vec<Round>,
    /// Medians over the rounds.
    pub messages_per_s: f64,
    pub bytes_per_s: f64,
    pub reading_p99_ratio: f64,
    pub stalled_p99_ratio: f64,
    pub goal_p99_ratio: f64,
    /// The loop's figures of the median round (by the stalled ratio), per phase.
    pub loop_none: LoopFigures,
    pub loop_reading: LoopFigures,
    pub loop_stalled: LoopFigures,
    /// The synthetic camera on the bus in every phase (width, height, Hz).
    pub camera: (u32, u32, f64),
    pub goal_met: GoalMet,
}

fn others() -> Vec<usize> {
    // loop_run pins control to the last CPU; the bridge gets the others.
    (0..kino_rt::num_cpus().saturating_sub(1)).collect()
}

fn subscribe_all(c: &mut FoxgloveClient) -> Result<()> {
    c.wait_for_channels(&["/tf", "/joint_states"], Duration::from_secs(10))?;
    let topics: Vec<String> = c.channels().map(|ch| ch.topic.clone()).collect();
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    c.subscribe(&refs)?;
    Ok(())
}

fn phase_none(seconds: f64) -> Result<LoopFigures> {
    let root = unique_root("bench-fox-none");
    with_camera(&root, || Ok(loop_run(&root, seconds, |_| Ok(()))?.0.into()))
}

fn phase_reading(seconds: f64) -> Result<(LoopFigures, Served)> {
    let root = unique_root("bench-fox-read");
    with_camera(&root, || reading(&root, seconds))
}

fn reading(root: &str, seconds: f64) -> Result<(LoopFigures, Served)> {
    let bridge = BridgeChild::start(root, "127.0.0.1:0", &others())?;
    let addr = bridge.addr().parse().context("the bridge's address")?;
    let stop = Arc::new(AtomicBool::new(false));
    let reader = {
        let stop = stop.clone();
        std::thread::spawn(move || -> Result<Served> {
            let mut c = FoxgloveClient::connect(addr, Duration::from_secs(5))?;
            subscribe_all(&mut c)?;
            let b0 = c.bytes;
            let mut messages = 0u64;
            let t0 = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                if c.next_message(Duration::from_millis(50))?.is_some() {
                    messages += 1;
                }
            }
            let s = t0.elapsed().as_secs_f64();
            let bytes = c.bytes - b0;
            Ok(Served {
                seconds: s,
                messages,
                bytes,
                messages_per_s: messages as f64 / s.max(1e-3),
                bytes_per_s: bytes as f64 / s.max(1e-3),
            })
        })
    };
    let run = loop_run(root, seconds, |_| Ok(()));
    stop.store(true, Ordering::Relaxed);
    let served = reader
        .join()
        .map_err(|_| anyhow::anyhow!("the reading client panicked"))?;
    bridge.stop();
    let (ctl, _) = run?;
    Ok((ctl.into(), served?))
}

fn phase_stalled(seconds: f64) -> Result<(LoopFigures, u64)> {
    let root = unique_root("bench-fox-stall");
    with_camera(&root, || stalled(&root, seconds))
}

fn stalled(root: &str, seconds: f64) -> Result<(LoopFigures, u64)> {
    let bridge = BridgeChild::start(root, "127.0.0.1:0", &others())?;
    let addr = bridge.addr().parse().context("the bridge's address")?;
    let mut c = FoxgloveClient::connect(addr, Duration::from_secs(5))?;
    subscribe_all(&mut c)?;
    // From here on the client reads nothing.
    let run = loop_run(root, seconds, |_| Ok(()));
    // The counters file is rewritten every second.
    std::thread::sleep(Duration::from_millis(1100));
    let dropped = bridge
        .stats()
        .and_then(|v| v["outbox"]["frames_dropped"].as_u64())
        .unwrap_or(0);
    drop(c);
    bridge.stop();
    let (ctl, _) = run?;
    Ok((ctl.into(), dropped))
}

/// Runs `rounds` interleaved rounds of `seconds` per phase.
pub fn bench_foxglove(seconds: f64, rounds: usize) -> Result<FoxgloveBench> {
    let mut rs = Vec::new();
    let mut figures = Vec::new();
    for _ in 0..rounds.max(1) {
        let none = phase_none(seconds)?;
        let (reading, served) = phase_reading(seconds)?;
        let (stalled, dropped) = phase_stalled(seconds)?;
        let base = (none.p99_us as f64).max(1.0);
        rs.push(Round {
            p99_us: [none.p99_us, reading.p99_us, stalled.p99_us],
            p50_us: [none.p50_us, reading.p50_us, stalled.p50_us],
            overruns: [none.overruns, reading.overruns, stalled.overruns],
            allocations: [none.allocations, reading.allocations, stalled.allocations],
            reading_p99_ratio: reading.p99_us as f64 / base,
            stalled_p99_ratio: stalled.p99_us as f64 / base,
            served,
            stalled_frames_dropped: dropped,
        });
        figures.push((none, reading, stalled));
    }
    let mut idx: Vec<usize> = (0..rs.len()).collect();
    idx.sort_by(|&i, &j| rs[i].stalled_p99_ratio.total_cmp(&rs[j].stalled_p99_ratio));
    let (none, reading, stalled) = figures[idx[idx.len() / 2]].clone();
    let reading_p99_ratio = median(rs.iter().map(|r| r.reading_p99_ratio).collect());
    let stalled_p99_ratio = median(rs.iter().map(|r| r.stalled_p99_ratio).collect());
    Ok(FoxgloveBench {
        loop_seconds: seconds,
        messages_per_s: median(rs.iter().map(|r| r.served.messages_per_s).collect()),
        bytes_per_s: median(rs.iter().map(|r| r.served.bytes_per_s).collect()),
        reading_p99_ratio,
        stalled_p99_ratio,
        goal_p99_ratio: GOAL_P99_RATIO,
        goal_met: GoalMet {
            no_loop_allocations: rs.iter().all(|r| r.allocations == [0, 0, 0]),
            reading_p99_ratio: reading_p99_ratio <= GOAL_P99_RATIO,
            stalled_p99_ratio: stalled_p99_ratio <= GOAL_P99_RATIO,
        },
        rounds: rs,
        loop_none: none,
        loop_reading: reading,
        loop_stalled: stalled,
        camera: CAMERA,
    })
}
