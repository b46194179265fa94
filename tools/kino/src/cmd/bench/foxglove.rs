//! `kino bench foxglove`: the loop without the live view, with a reading client and with a stalled client, in
//! interleaved rounds (`kino_benchmarks::foxglove`).

use anyhow::Result;
use kino_benchmarks::foxglove::{bench_foxglove, GOAL_P99_RATIO};

use crate::output::print;

#[derive(clap::Args)]
pub struct Args {
    /// Length of each loop phase (none, reading, stalled), s.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Interleaved rounds of the three phases: the ratios are medians over the rounds.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
}

pub fn run(a: Args, json: bool) -> Result<()> {
    let out = bench_foxglove(a.seconds, a.rounds)?;
    if json {
        return print(&out, true);
    }
    let met = |ok: bool| if ok { "met" } else { "NOT met" };
    println!(
        "served to one reading client: {:.0} messages/s, {:.0} kB/s (median of {} rounds; a {}×{} camera at \
         {} Hz on the bus in every phase)",
        out.messages_per_s,
        out.bytes_per_s / 1e3,
        out.rounds.len(),
        out.camera.0,
        out.camera.1,
        out.camera.2
    );
    for (name, f) in [
        ("without the view", &out.loop_none),
        ("with a reading client", &out.loop_reading),
        ("with a stalled client", &out.loop_stalled),
    ] {
        println!(
            "control loop {name} ({:.1} s): {} ticks, wake p50/p99/max {}/{}/{} µs, {} overruns, {} allocations",
            out.loop_seconds, f.ticks, f.p50_us, f.p99_us, f.max_us, f.overruns, f.allocations
        );
    }
    let dropped: Vec<u64> = out
        .rounds
        .iter()
        .map(|r| r.stalled_frames_dropped)
        .collect();
    println!("the stalled client's outbox dropped {dropped:?} data frames (per round)");
    println!(
        "p99 ratio over the loop without the view, median: reading {:.3} ({}), stalled {:.3} ({}); goal ≤ {GOAL_P99_RATIO}",
        out.reading_p99_ratio,
        met(out.goal_met.reading_p99_ratio),
        out.stalled_p99_ratio,
        met(out.goal_met.stalled_p99_ratio)
    );
    Ok(())
}
