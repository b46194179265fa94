//! `kino bench isolation`: the loop's statistics without and with misbehaving neighbours, in interleaved rounds
//! (baseline, fault, baseline, fault, …) so that a host stall lands in either phase with the same odds; the median
//! of the per-round ratios is the figure, every round is reported beside it.

use std::path::Path;

use anyhow::Result;
use kino_control::LoopReport;
use kino_launch::child::unique_root;
use serde::Serialize;

use crate::control_loop::loop_run;
use crate::fault::run_fault_helpers;
use crate::stats::median;

/// One baseline phase and the fault phase after it.
#[derive(Debug, Clone, Serialize)]
pub struct IsolationRound {
    pub baseline_p50_us: u64,
    pub baseline_p99_us: u64,
    pub baseline_max_us: u64,
    pub fault_p50_us: u64,
    pub fault_p99_us: u64,
    pub fault_max_us: u64,
    pub p99_ratio: f64,
    pub p50_ratio: f64,
    pub overruns_baseline: u64,
    pub overruns_fault: u64,
    pub fault_helper_kills: u64,
}

/// `kino bench isolation --json`.
#[derive(Debug, Clone, Serialize)]
pub struct IsolationBench {
    pub seconds_per_phase: f64,
    pub rounds: Vec<IsolationRound>,
    /// Median over the rounds of fault p99 / baseline p99 (and p50) wake latency.
    pub p99_ratio: f64,
    pub p50_ratio: f64,
    /// The round whose p99 ratio is the median, in full.
    pub baseline: LoopReport,
    pub fault: LoopReport,
    /// Summed over the rounds: counts that noise cannot fake.
    pub fault_helper_kills: u64,
    pub overruns_baseline: u64,
    pub overruns_fault: u64,
    pub invalid_commands: u64,
    pub allocations_baseline: u64,
    pub allocations_fault: u64,
    pub backend_damping_steps_baseline: u64,
    pub backend_damping_steps_fault: u64,
}

#[derive(Default)]
struct Totals {
    kills: u64,
    overruns_baseline: u64,
    overruns_fault: u64,
    invalid_commands: u64,
    allocations_baseline: u64,
    allocations_fault: u64,
    damping_baseline: u64,
    damping_fault: u64,
}

fn ratio(x: u64, y: u64) -> f64 {
    x as f64 / (y as f64).max(1.0)
}

/// `rounds` × (a baseline phase, then a phase with the fault helpers that `kino` runs), each `seconds` long.
pub fn bench_isolation(kino: &Path, seconds: f64, rounds: usize) -> Result<IsolationBench> {
    let mut runs: Vec<(IsolationRound, LoopReport, LoopReport)> = Vec::new();
    let mut total = Totals::default();
    for _ in 0..rounds.max(1) {
        let (base_ctl, base_sim) = loop_run(&unique_root("bench-iso-base"), seconds, |_| Ok(()))?;
        let mut kills = 0u64;
        let (fault_ctl, fault_sim) = loop_run(&unique_root("bench-iso-fault"), seconds, |root| {
            kills = run_fault_helpers(kino, root, seconds)?;
            Ok(())
        })?;
        let (b, f) = (base_ctl.loop_report, fault_ctl.loop_report);
        total.kills += kills;
        total.overruns_baseline += b.overruns;
        total.overruns_fault += f.overruns;
        total.invalid_commands += base_sim.invalid_commands + fault_sim.invalid_commands;
        total.allocations_baseline += b.allocations_in_loop;
        total.allocations_fault += f.allocations_in_loop;
        total.damping_baseline += base_sim.backend_damping_steps;
        total.damping_fault += fault_sim.backend_damping_steps;
        let round = IsolationRound {
            baseline_p50_us: b.wake_latency_us.p50,
            baseline_p99_us: b.wake_latency_us.p99,
            baseline_max_us: b.wake_latency_us.max,
            fault_p50_us: f.wake_latency_us.p50,
            fault_p99_us: f.wake_latency_us.p99,
            fault_max_us: f.wake_latency_us.max,
            p99_ratio: ratio(f.wake_latency_us.p99, b.wake_latency_us.p99),
            p50_ratio: ratio(f.wake_latency_us.p50, b.wake_latency_us.p50),
            overruns_baseline: b.overruns,
            overruns_fault: f.overruns,
            fault_helper_kills: kills,
        };
        runs.push((round, b, f));
    }
    let p99_ratio = median(runs.iter().map(|r| r.0.p99_ratio).collect());
    let p50_ratio = median(runs.iter().map(|r| r.0.p50_ratio).collect());
    let mut idx: Vec<usize> = (0..runs.len()).collect();
    idx.sort_by(|&i, &j| runs[i].0.p99_ratio.total_cmp(&runs[j].0.p99_ratio));
    let mid = idx[idx.len() / 2];
    let (baseline, fault) = (runs[mid].1.clone(), runs[mid].2.clone());
    Ok(IsolationBench {
        seconds_per_phase: seconds,
        p99_ratio,
        p50_ratio,
        baseline,
        fault,
        fault_helper_kills: total.kills,
        overruns_baseline: total.overruns_baseline,
        overruns_fault: total.overruns_fault,
        invalid_commands: total.invalid_commands,
        allocations_baseline: total.allocations_baseline,
        allocations_fault: total.allocations_fault,
        backend_damping_steps_baseline: total.damping_baseline,
        backend_damping_steps_fault: total.damping_fault,
        rounds: runs.into_iter().map(|r| r.0).collect(),
    })
}
