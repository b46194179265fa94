//! `kino bench retarget | path | keyframes | bridge`: the services' and the keyframe extraction's own figures.

use std::path::PathBuf;

use anyhow::{Context, Result};
use kino_benchmarks::retarget as retargetbench;
use kino_benchmarks::{bridge as bridgebench, keyframes as kfbench, path as pathbench};

use super::super::path::LimitArgs;
use crate::output::print;

#[derive(clap::Args)]
pub struct RetargetArgs {
    #[arg(long, default_value_t = 200)]
    pub trials: usize,
    #[arg(long, default_value_t = 20)]
    pub iterations: usize,
}

#[derive(clap::Args)]
pub struct PathArgs {
    /// Random start/goal pairs.
    #[arg(long, default_value_t = 20_000)]
    pairs: usize,
    /// Goals lie within this distance of their start (m).
    #[arg(long, default_value_t = 5.0)]
    radius: f64,
    /// Passes over the pairs.
    #[arg(long, default_value_t = 3)]
    passes: usize,
    #[arg(long, default_value_t = 0x6b69_6e6f)]
    seed: u64,
    #[command(flatten)]
    limits: LimitArgs,
}

#[derive(clap::Args)]
pub struct KeyframesArgs {
    /// Clip to process (default: the box clip NPZ in $KINO_SHARED or ../shared).
    #[arg(long)]
    pub clip: Option<PathBuf>,
    /// Minimum measuring time, s.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
}

#[derive(clap::Args)]
pub struct BridgeArgs {
    /// LowState streaming time per phase, seconds.
    #[arg(long, default_value_t = 6.0)]
    seconds: f64,
    /// The `control` binary (default: $KINO_CONTROL_BIN, or next to this executable).
    #[arg(long)]
    control_bin: Option<PathBuf>,
}

pub fn retarget(a: RetargetArgs, json: bool) -> Result<()> {
    let mjcf = retargetbench::default_shared().join("robots/g1/g1_mjlab_nomesh.xml");
    let r = retargetbench::run(
        &retargetbench::default_python(),
        &mjcf,
        a.trials,
        a.iterations,
    )?;
    if json {
        return print(&r, true);
    }
    for (name, f) in [("dls", &r.dls), ("qp", &r.qp), ("mink", &r.mink)] {
        println!(
            "{name:<5} p50 {:.3} ms  p99 {:.3} ms  max error {:.3} mm",
            f.p50_ms, f.p99_ms, f.max_err_mm
        );
    }
    println!(
        "({} trials × {} iterations; QP within limits: {})",
        r.trials, r.iterations, r.qp_within_limits
    );
    Ok(())
}

pub fn path(a: PathArgs, json: bool) -> Result<()> {
    let cfg = pathbench::BenchConfig {
        pairs: a.pairs,
        radius_m: a.radius,
        passes: a.passes,
        seed: a.seed,
        limits: a.limits.limits(),
    };
    let r = pathbench::run(&cfg).context("path benchmark")?;
    if json {
        return print(&r, true);
    }
    let row = |name: &str, s: &pathbench::Stats| {
        println!(
            "{name:<34} p50 {:>7.3} µs  p99 {:>7.3} µs  max {:>8.3} µs  chunked {:>7.3} µs",
            s.p50_us, s.p99_us, s.max_us, s.chunk_median_us
        )
    };
    row("plan + sample + select (ours)", &r.full_plan);
    row("shortest Dubins (ours)", &r.dubins_ours);
    row("shortest Dubins (dubins_paths)", &r.dubins_reference);
    row("dubins_paths + sample_many", &r.reference_path_and_samples);
    let g = &r.agreement;
    println!(
        "{} arcs, {} Dubins; {:.2} goals, {:.1} samples per plan; words agree {}/{}, max segment diff {:.2e} m",
        r.arcs, r.dubins, r.mean_goals, r.mean_samples, g.same_word, g.compared, g.max_segment_diff_m
    );
    println!(
        "goal p99 ≤ {} µs: {}; path speed-up vs dubins_paths p50 {:.2}×, chunked {:.2}×",
        r.goal_full_plan_p99_us,
        r.meets_full_plan_goal,
        r.path_speedup_p50,
        r.path_speedup_chunk_median
    );
    Ok(())
}

pub fn keyframes(a: KeyframesArgs, json: bool) -> Result<()> {
    let r = kfbench::bench_keyframes(a.clip, a.seconds)?;
    if json {
        return print(&r, true);
    }
    println!(
        "keyframes: {:.0} frames/s (load {:.0}, FK + extraction {:.0}) over {} runs of {}",
        r.frames_per_s, r.load_frames_per_s, r.fk_extract_frames_per_s, r.iterations, r.clip
    );
    Ok(())
}

pub fn bridge(a: BridgeArgs, json: bool) -> Result<()> {
    anyhow::ensure!(
        a.seconds > 0.5 && a.seconds <= 120.0,
        "--seconds must lie in (0.5, 120]"
    );
    let report = bridgebench::run(&bridgebench::BenchOptions {
        seconds: a.seconds,
        control_bin: a.control_bin,
    })?;
    if json {
        println!("{report}");
        return Ok(());
    }
    let g = |p: &str| report.pointer(p).cloned().unwrap_or_default();
    println!(
        "dds only: p50 {} µs, p99 {} µs | through bridge: p50 {} µs, p99 {} µs, max {} µs | added p50 {} µs, \
         p99 {} µs (goal ≤ 50) | commands CRC ok {}, bad {}",
        g("/dds_only/p50_us"), g("/dds_only/p99_us"), g("/through_bridge/p50_us"), g("/through_bridge/p99_us"),
        g("/through_bridge/max_us"), g("/added_p50_us"), g("/added_p99_us"), g("/commands_crc_ok"),
        g("/commands_crc_bad"),
    );
    Ok(())
}
