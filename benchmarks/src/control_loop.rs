//! `kino bench loop`, and the control + kinematic-plant run the isolation and recorder benchmarks build on.

use std::time::Duration;

use anyhow::{bail, Result};
use kino_launch::child::{self, scratch_dir, unique_root, Launch};
use kino_launch::report::{read_report, BackendReport, ControlReport, Percentiles, RtReport};
use serde::Serialize;

/// One control + kinematic-plant run of `seconds` in real-time mode, control pinned to the last CPU; `during`
/// runs while the loop does. Returns the two processes' reports.
pub fn loop_run(
    root: &str,
    seconds: f64,
    during: impl FnOnce(&str) -> Result<()>,
) -> Result<(ControlReport, BackendReport)> {
    let dir = scratch_dir("bench", root)?;
    let (sim_json, ctl_json) = (dir.join("sim.json"), dir.join("control.json"));
    let ctl_cpu = kino_rt::num_cpus().saturating_sub(1);
    let mut sim = Launch::project("sim")?
        .root(root)
        .arg("--report-json")
        .arg(&sim_json)
        .quiet()
        .spawn()?;
    std::thread::sleep(Duration::from_millis(200));
    let mut ctl = Launch::project("control")?
        .root(root)
        .args([
            "--cpu",
            &ctl_cpu.to_string(),
            "--seconds",
            &seconds.to_string(),
        ])
        .arg("--report-json")
        .arg(&ctl_json)
        .quiet()
        .spawn()?;
    let r = during(root);
    let status = ctl.wait()?;
    child::stop_all(&mut [&mut sim]);
    r?;
    if !status.success() {
        bail!("control exited with {status}");
    }
    Ok((read_report(&ctl_json)?, read_report(&sim_json)?))
}

/// p50 / p99 / max of the loop's compute time, µs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Compute {
    pub p50: u64,
    pub p99: u64,
    pub max: u64,
}

/// `kino bench loop --json`.
#[derive(Debug, Clone, Serialize)]
pub struct LoopBench {
    pub seconds: f64,
    pub ticks: u64,
    pub overruns: u64,
    pub skipped_ticks: u64,
    pub wake_latency_us: Percentiles,
    pub compute_us: Compute,
    pub allocations_in_loop: u64,
    pub voluntary_switches_per_tick: f64,
    pub involuntary_switches: u64,
    pub rt: RtReport,
    pub backend: BackendReport,
}

/// Control + kinematic plant for `seconds`: wake latency, compute, allocations, switches.
pub fn bench_loop(seconds: f64) -> Result<LoopBench> {
    let (ctl, sim) = loop_run(&unique_root("bench-loop"), seconds, |_| Ok(()))?;
    let l = ctl.loop_report;
    Ok(LoopBench {
        seconds,
        ticks: l.ticks,
        overruns: l.overruns,
        skipped_ticks: l.skipped_ticks,
        wake_latency_us: l.wake_latency_us,
        compute_us: Compute {
            p50: l.compute_us.p50,
            p99: l.compute_us.p99,
            max: l.compute_us.max,
        },
        allocations_in_loop: l.allocations_in_loop,
        voluntary_switches_per_tick: l.voluntary_switches_per_tick,
        involuntary_switches: l.involuntary_switches,
        rt: ctl.rt,
        backend: sim,
    })
}
