//! `kino bench recorder`: the loop without / with the recorder in interleaved rounds, then the recorder's
//! throughput at a multiple of the real rates (`kino_benchmarks::recorder`).

use anyhow::Result;
use kino_benchmarks::recorder::{
    bench_recorder, RecorderBenchConfig, GOAL_MAX_LOSS_FRACTION, GOAL_P99_RATIO,
};

use crate::output::print;

#[derive(clap::Args)]
pub struct Args {
    /// Topic rates as a multiple of the real ones (500 Hz state and command, …).
    #[arg(long, default_value_t = 10.0)]
    pub multiplier: f64,
    /// Length of the throughput measurement at the multiplier, s.
    #[arg(long, default_value_t = 5.0)]
    pub duration_s: f64,
    /// Length of each control-loop phase (without, then with the recorder), s; 0 skips them.
    #[arg(long, default_value_t = 5.0)]
    pub loop_seconds: f64,
    /// Rounds of the two loop phases, interleaved (without, with, without, with, …): the ratios are the medians
    /// over the rounds, so that one host stall landing in one phase does not decide them.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Keep the recording and print its path.
    #[arg(long)]
    pub keep: bool,
}

pub fn run(a: Args, json: bool) -> Result<()> {
    let out = bench_recorder(&RecorderBenchConfig {
        multiplier: a.multiplier,
        duration_s: a.duration_s,
        loop_seconds: a.loop_seconds,
        rounds: a.rounds,
        keep: a.keep,
    })?;
    if json {
        return print(&out, true);
    }
    let met = |ok: bool| if ok { "met" } else { "NOT met" };
    let r = &out.throughput;
    println!(
        "recorder at {}x real rates for {:.1} s: {:.0} bus samples/s, {:.0} MCAP messages/s, {:.2} MB/s in, \
         {:.2} MB/s to disk, CPU {:.1} % of one core, loss {:.4} % (goal at 10x: no queue drops, loss ≤ {} %: {})",
        r.multiplier,
        r.duration_s,
        r.messages_per_s,
        r.mcap_messages_per_s,
        r.payload_mb_per_s,
        r.file_mb_per_s,
        r.cpu_share * 100.0,
        r.loss_fraction * 100.0,
        GOAL_MAX_LOSS_FRACTION * 100.0,
        met(out.goal_met.throughput_10x)
    );
    if let Some(l) = &out.loop_part {
        for (name, f) in [
            ("without recorder", &l.loop_without_recorder),
            ("with recorder", &l.loop_with_recorder),
        ] {
            println!(
                "control loop {name} ({:.1} s): {} ticks, wake p50/p99/max {}/{}/{} µs, {} overruns, {} allocations",
                l.loop_seconds, f.ticks, f.p50_us, f.p99_us, f.max_us, f.overruns, f.allocations
            );
        }
        let rec = &l.loop_recorder;
        println!(
            "recorder during the loop: {} samples received, {} missed, {} queue drops",
            rec.received, rec.missed, rec.queue_drops
        );
        println!(
            "p99 ratio with/without the recorder, median of {} rounds: {:.3} (goal ≤ {GOAL_P99_RATIO}: {})",
            l.rounds.len(),
            l.p99_ratio,
            met(out.goal_met.p99_ratio == Some(true))
        );
    }
    Ok(())
}
