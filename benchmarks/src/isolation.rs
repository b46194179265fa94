//! `kino bench isolation`: the loop's statistics without and with misbehaving neighbours.

use std::path::Path;

use anyhow::Result;
use kino_control::LoopReport;
use kino_launch::child::unique_root;
use serde::Serialize;

use crate::control_loop::loop_run;
use crate::fault::run_fault_helpers;

/// `kino bench isolation --json`.
#[derive(Debug, Clone, Serialize)]
pub struct IsolationBench {
    pub seconds_per_phase: f64,
    pub baseline: LoopReport,
    pub fault: LoopReport,
    pub fault_helper_kills: u64,
    pub p99_ratio: f64,
    pub p50_ratio: f64,
    pub overruns_baseline: u64,
    pub overruns_fault: u64,
    pub invalid_commands: u64,
    pub backend_damping_steps_baseline: u64,
    pub backend_damping_steps_fault: u64,
}

/// A baseline phase, then a phase with the fault helpers (`kino` runs them), each `seconds` long.
pub fn bench_isolation(kino: &Path, seconds: f64) -> Result<IsolationBench> {
    let (base_ctl, base_sim) = loop_run(&unique_root("bench-iso-base"), seconds, |_| Ok(()))?;
    let mut kills = 0u64;
    let (fault_ctl, fault_sim) = loop_run(&unique_root("bench-iso-fault"), seconds, |root| {
        kills = run_fault_helpers(kino, root, seconds)?;
        Ok(())
    })?;
    let (b, f) = (base_ctl.loop_report, fault_ctl.loop_report);
    let ratio = |x: u64, y: u64| x as f64 / (y as f64).max(1.0);
    Ok(IsolationBench {
        seconds_per_phase: seconds,
        fault_helper_kills: kills,
        p99_ratio: ratio(f.wake_latency_us.p99, b.wake_latency_us.p99),
        p50_ratio: ratio(f.wake_latency_us.p50, b.wake_latency_us.p50),
        overruns_baseline: b.overruns,
        overruns_fault: f.overruns,
        invalid_commands: base_sim.invalid_commands + fault_sim.invalid_commands,
        backend_damping_steps_baseline: base_sim.backend_damping_steps,
        backend_damping_steps_fault: fault_sim.backend_damping_steps,
        baseline: b,
        fault: f,
    })
}
