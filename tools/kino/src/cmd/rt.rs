//! `kino rt check`: the host's real-time readiness, item by item with a verdict and the fix, then the wake-up
//! latency on the control CPU (`kino_rt::check`). Reports what it finds and exits 0 on any host.

use anyhow::{ensure, Result};
use kino_rt::check::run_check;

use crate::output::print;

#[derive(clap::Subcommand)]
pub enum RtCmd {
    /// Kernel preemption, isolation, RT throttling, governor, IRQs, memlock, SMT, swap; then wake-up latency at
    /// 500 Hz and 1 kHz on the control CPU (SCHED_FIFO when permitted).
    Check(CheckArgs),
}

#[derive(clap::Args)]
pub struct CheckArgs {
    /// Seconds of wake-ups at each rate (0: host items only).
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// The control CPU (default: the last online CPU; the robot's control unit uses 3).
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority of the measuring thread (the control unit's).
    #[arg(long, default_value_t = 80)]
    priority: i32,
}

pub fn run(c: RtCmd, json: bool) -> Result<()> {
    match c {
        RtCmd::Check(a) => check(a, json),
    }
}

fn check(a: CheckArgs, json: bool) -> Result<()> {
    ensure!(
        a.seconds.is_finite() && (0.0..=600.0).contains(&a.seconds),
        "--seconds must be within 0..=600, got {}",
        a.seconds
    );
    let cpu = a.cpu.unwrap_or(kino_rt::num_cpus() - 1);
    let r = run_check(cpu, a.seconds, a.priority);
    if json {
        return print(&r, true);
    }
    println!("real-time readiness of this host, control cpu {cpu}:");
    for i in &r.items {
        println!("  [{:7}] {:24} {}", i.verdict.name(), i.name, i.value);
        if !i.fix.is_empty() {
            println!("  {:9} {:24} fix: {}", "", "", i.fix);
        }
    }
    let l = r.wake_latency_us;
    println!(
        "wake-up latency (µs): p50 {}  p99 {}  p99.9 {}  max {}",
        l.p50, l.p99, l.p999, l.max
    );
    Ok(())
}
