//! `kino bench recorder`: phase A runs control + the kinematic plant alone, phase B the same with the `recorder`
//! process recording every topic of that root at the real rates (both on private roots, interleaved rounds, in
//! one run), then the throughput measurement at a multiple of the real rates ([`crate::recorder_throughput`]).
//! The median p99 wake-latency ratio B/A is compared with [`GOAL_P99_RATIO`]. On a noisy host the ratio mostly
//! measures the host: compare repeated runs.

use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::Duration;

use anyhow::{bail, ensure, Context, Result};
use kino_launch::child::{self, unique_root, Launch, Output};
use kino_launch::report::{ControlReport, RtReport};
use kino_recorder::RecordingSummary;
use serde::Serialize;

use crate::stats::median;

use crate::control_loop::{loop_run, Compute};
use crate::recorder_throughput::{self as throughput, BenchConfig, BenchReport};

/// The goals: the loop's wake-latency p99 with the recorder at most 5 % above the one without it, and the
/// recorder keeping up with 10× the real rates (no queue drops, at most 0.1 % of the samples lost).
pub const GOAL_P99_RATIO: f64 = 1.05;
pub const GOAL_MULTIPLIER: f64 = 10.0;
pub const GOAL_MAX_LOSS_FRACTION: f64 = 0.001;

/// The control loop's figures of one phase.
#[derive(Debug, Clone, Serialize)]
pub struct LoopFigures {
    pub ticks: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub p999_us: u64,
    pub max_us: u64,
    pub compute_us: Compute,
    pub overruns: u64,
    pub skipped_ticks: u64,
    pub allocations: u64,
    pub voluntary_switches_per_tick: f64,
    pub involuntary_switches: u64,
    pub rt: RtReport,
}

impl From<ControlReport> for LoopFigures {
    fn from(c: ControlReport) -> Self {
        let l = c.loop_report;
        Self {
            ticks: l.ticks,
            p50_us: l.wake_latency_us.p50,
            p99_us: l.wake_latency_us.p99,
            p999_us: l.wake_latency_us.p999,
            max_us: l.wake_latency_us.max,
            compute_us: Compute {
                p50: l.compute_us.p50,
                p99: l.compute_us.p99,
                max: l.compute_us.max,
            },
            overruns: l.overruns,
            skipped_ticks: l.skipped_ticks,
            allocations: l.allocations_in_loop,
            voluntary_switches_per_tick: l.voluntary_switches_per_tick,
            involuntary_switches: l.involuntary_switches,
            rt: c.rt,
        }
    }
}

/// What the recorder saw during phase B.
#[derive(Debug, Clone, Serialize)]
pub struct LoopRecorder {
    pub received: u64,
    pub missed: u64,
    pub queue_drops: u64,
    pub robot_state_received: Option<u64>,
    pub robot_state_missed: Option<u64>,
    pub mcap_messages: u64,
    pub cpu_share: f64,
    pub file_bytes: u64,
    pub path: Option<String>,
}

/// One round: without, with, and the recorder.
#[derive(Debug, Clone)]
pub struct Round {
    pub without: LoopFigures,
    pub with: LoopFigures,
    pub recorder: LoopRecorder,
}

impl Round {
    fn p99_ratio(&self) -> f64 {
        self.with.p99_us as f64 / (self.without.p99_us as f64).max(1.0)
    }
    fn p50_ratio(&self) -> f64 {
        self.with.p50_us as f64 / (self.without.p50_us as f64).max(1.0)
    }
}

/// The `recorder` process on `root`, off the control loop's CPU; returns once it records (it printed its path).
fn start_recorder(root: &str, out_dir: &Path) -> Result<(Child, PathBuf)> {
    let ncpu = kino_rt::num_cpus();
    // loop_run pins control to the last CPU; the recorder gets the others.
    let cpus: Vec<String> = (0..ncpu.saturating_sub(1)).map(|c| c.to_string()).collect();
    let mut l = Launch::project("recorder")?
        .root(root)
        .args(["--name", "loop.mcap", "--json", "--out"])
        .arg(out_dir)
        .output(Output::PipedStdout);
    if !cpus.is_empty() {
        l = l.arg("--cpus").arg(cpus.join(","));
    }
    let mut c = l.spawn()?;
    let mut first = String::new();
    let stdout = c.stdout.as_mut().context("recorder stdout")?;
    std::io::BufReader::new(stdout).read_line(&mut first)?;
    match first.trim().strip_prefix("recording ") {
        Some(p) => Ok((c, PathBuf::from(p))),
        None => {
            let status = c.wait()?;
            bail!("the recorder did not start ({status}): {first:?}")
        }
    }
}

/// Stops the recorder with SIGTERM and returns its final summary (its --json line).
fn stop_recorder(mut c: Child) -> Result<Option<RecordingSummary>> {
    child::terminate(&c);
    let mut rest = String::new();
    if let Some(out) = c.stdout.as_mut() {
        out.read_to_string(&mut rest)?;
    }
    let status = c.wait()?;
    ensure!(status.success(), "the recorder exited with {status}");
    let line = rest
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("");
    Ok(serde_json::from_str(line).ok())
}

fn loop_round(seconds: f64, out_dir: &Path, keep: bool) -> Result<Round> {
    let (without, _) = loop_run(&unique_root("bench-rec-a"), seconds, |_| Ok(()))?;
    let root_b = unique_root("bench-rec-b");
    let (rec, path) = start_recorder(&root_b, out_dir)?;
    let run = loop_run(&root_b, seconds, |_| Ok(()));
    let summary = stop_recorder(rec);
    let (with, _) = run?;
    let summary = summary?;
    let stats = summary.as_ref().map(|s| &s.stats);
    let topics = stats.map(|s| &s.topics);
    let sum = |f: fn(&kino_recorder::sink::TopicCounts) -> u64| {
        topics.map_or(0, |t| t.values().map(f).sum())
    };
    let robot = topics.and_then(|t| t.get("robot_state"));
    let recorder = LoopRecorder {
        received: sum(|t| t.received),
        missed: sum(|t| t.missed),
        queue_drops: sum(|t| t.queue_drops),
        robot_state_received: robot.map(|t| t.received),
        robot_state_missed: robot.map(|t| t.missed),
        mcap_messages: stats.map_or(0, |s| s.messages),
        cpu_share: summary.as_ref().map_or(0.0, |s| {
            (s.stats.poller_cpu_ns + s.stats.writer_cpu_ns) as f64 / 1e9 / s.duration_s.max(1e-3)
        }),
        file_bytes: std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0),
        path: keep.then(|| path.display().to_string()),
    };
    if !keep {
        let _ = std::fs::remove_file(&path);
    }
    Ok(Round {
        without: without.into(),
        with: with.into(),
        recorder,
    })
}

/// One round's figures in the summary.
#[derive(Debug, Clone, Serialize)]
pub struct RoundSummary {
    pub p50_us: [u64; 2],
    pub p99_us: [u64; 2],
    pub overruns: [u64; 2],
    pub p99_ratio: f64,
    pub p50_ratio: f64,
}

/// Which goals were met.
#[derive(Debug, Clone, Serialize)]
pub struct GoalMet {
    pub throughput_10x: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_loop_allocations: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p99_ratio: Option<bool>,
}

/// The loop part, when it ran.
#[derive(Debug, Clone, Serialize)]
pub struct LoopPart {
    pub loop_seconds: f64,
    pub rounds: Vec<RoundSummary>,
    pub loop_without_recorder: LoopFigures,
    pub loop_with_recorder: LoopFigures,
    pub loop_recorder: LoopRecorder,
    pub p99_ratio: f64,
    pub p50_ratio: f64,
}

/// `kino bench recorder --json`.
#[derive(Debug, Clone, Serialize)]
pub struct RecorderBench {
    pub throughput: BenchReport,
    pub goal_multiplier: f64,
    pub goal_max_loss_fraction: f64,
    pub goal_p99_ratio: f64,
    #[serde(flatten)]
    pub loop_part: Option<LoopPart>,
    pub goal_met: GoalMet,
}

/// What to run.
#[derive(Debug, Clone, Copy)]
pub struct RecorderBenchConfig {
    pub multiplier: f64,
    pub duration_s: f64,
    /// 0 skips the loop phases.
    pub loop_seconds: f64,
    pub rounds: usize,
    pub keep: bool,
}

/// Runs the rounds of the loop phases, then the throughput measurement.
pub fn bench_recorder(c: &RecorderBenchConfig) -> Result<RecorderBench> {
    let mut cfg = BenchConfig::new(c.multiplier, Duration::from_secs_f64(c.duration_s));
    cfg.keep = c.keep;
    let mut rounds = Vec::new();
    if c.loop_seconds > 0.0 {
        for _ in 0..c.rounds.max(1) {
            rounds.push(loop_round(c.loop_seconds, &cfg.out_dir, c.keep)?);
        }
    }
    let r = throughput::run(&cfg)?;
    let throughput_met = r.multiplier >= GOAL_MULTIPLIER
        && r.queue_drops == 0
        && r.loss_fraction <= GOAL_MAX_LOSS_FRACTION;
    let mut goal_met = GoalMet {
        throughput_10x: throughput_met,
        no_loop_allocations: None,
        p99_ratio: None,
    };
    let loop_part = (!rounds.is_empty()).then(|| {
        // The round whose p99 ratio is the median is the one reported in full.
        let mut idx: Vec<usize> = (0..rounds.len()).collect();
        idx.sort_by(|&i, &j| rounds[i].p99_ratio().total_cmp(&rounds[j].p99_ratio()));
        let mid = rounds[idx[idx.len() / 2]].clone();
        let p99_ratio = median(rounds.iter().map(Round::p99_ratio).collect());
        goal_met.no_loop_allocations = Some(
            rounds
                .iter()
                .all(|r| r.without.allocations == 0 && r.with.allocations == 0),
        );
        goal_met.p99_ratio = Some(p99_ratio <= GOAL_P99_RATIO);
        LoopPart {
            loop_seconds: c.loop_seconds,
            rounds: rounds
                .iter()
                .map(|r| RoundSummary {
                    p50_us: [r.without.p50_us, r.with.p50_us],
                    p99_us: [r.without.p99_us, r.with.p99_us],
                    overruns: [r.without.overruns, r.with.overruns],
                    p99_ratio: r.p99_ratio(),
                    p50_ratio: r.p50_ratio(),
                })
                .collect(),
            loop_without_recorder: mid.without,
            loop_with_recorder: mid.with,
            loop_recorder: mid.recorder,
            p99_ratio,
            p50_ratio: median(rounds.iter().map(Round::p50_ratio).collect()),
        }
    });
    Ok(RecorderBench {
        throughput: r,
        goal_multiplier: GOAL_MULTIPLIER,
        goal_max_loss_fraction: GOAL_MAX_LOSS_FRACTION,
        goal_p99_ratio: GOAL_P99_RATIO,
        loop_part,
        goal_met,
    })
}
