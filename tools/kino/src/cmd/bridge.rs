//! `kino bench bridge`: LowState → LowCmd latency through the G1 bridge and the control loop on loopback DDS,
//! next to the DDS round trip alone, with the Python Cyclone DDS peer playing the robot
//! (implementation: `kino_g1_bridge::bench`).
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Print one JSON object (otherwise a short human summary).
    #[arg(long)]
    json: bool,
    /// LowState streaming time per phase, seconds.
    #[arg(long, default_value_t = 6.0)]
    seconds: f64,
    /// The `control` binary (default: $KINO_CONTROL_BIN, or next to this executable).
    #[arg(long)]
    control_bin: Option<PathBuf>,
}

pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.seconds > 0.5 && a.seconds <= 120.0,
        "--seconds must lie in (0.5, 120]"
    );
    let report = kino_g1_bridge::bench::run(&kino_g1_bridge::bench::BenchOptions {
        seconds: a.seconds,
        control_bin: a.control_bin,
    })?;
    if a.json {
        println!("{report}");
    } else {
        let g = |p: &str| report.pointer(p).cloned().unwrap_or_default();
        println!(
            "dds only: p50 {} µs, p99 {} µs | through bridge: p50 {} µs, p99 {} µs, max {} µs | added p50 {} µs, \
             p99 {} µs (goal ≤ 50) | commands CRC ok {}, bad {}",
            g("/dds_only/p50_us"),
            g("/dds_only/p99_us"),
            g("/through_bridge/p50_us"),
            g("/through_bridge/p99_us"),
            g("/through_bridge/max_us"),
            g("/added_p50_us"),
            g("/added_p99_us"),
            g("/commands_crc_ok"),
            g("/commands_crc_bad"),
        );
    }
    Ok(())
}
