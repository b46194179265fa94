//! `kino inspect`, `kino replay`, `kino plot`, `kino bench recorder`: thin fronts of `kino_recorder`.
use anyhow::Context;
use kino_recorder::{bench, plot, read, replay};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(clap::Args)]
pub struct InspectArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Print {topics: [{topic, schema, encoding, count, rate_hz, …}], start_s, end_s, …} as JSON.
    #[arg(long)]
    pub json: bool,
    /// Rewrite a damaged file (e.g. a recorder killed with -9) into a valid one with a summary.
    #[arg(long)]
    pub recover: bool,
    /// Where --recover writes (default: FILE with `.recovered.mcap`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Bus root to publish on.
    #[arg(long, default_value = "default")]
    pub root: String,
    /// Playback speed relative to the recording.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Publish as fast as possible (latest-value subscribers may then see only some samples).
    #[arg(long)]
    pub fast: bool,
    /// Only these topics (comma-separated bus names, e.g. robot_state,object_state).
    #[arg(long, value_delimiter = ',')]
    pub topics: Option<Vec<String>>,
    /// Header stamps: shifted to now (default) or as recorded.
    #[arg(long, value_enum, default_value_t = replay::StampMode::Shifted)]
    pub stamps: replay::StampMode,
    /// Wait up to this many seconds for a subscriber on every replayed topic.
    #[arg(long, default_value_t = 0.0)]
    pub wait_s: f64,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct PlotArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Topic (JSON channel), e.g. robot_state or /control_status.
    #[arg(long)]
    pub topic: String,
    /// Field path, e.g. q[3], header.seq, wake_p99_us.
    #[arg(long)]
    pub field: String,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1000)]
    pub width: u32,
    #[arg(long, default_value_t = 500)]
    pub height: u32,
}

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Topic rates as a multiple of the real ones (500 Hz state and command, …).
    #[arg(long, default_value_t = 10.0)]
    pub multiplier: f64,
    #[arg(long, default_value_t = 5.0)]
    pub duration_s: f64,
    /// Keep the recording and print its path.
    #[arg(long)]
    pub keep: bool,
    #[arg(long)]
    pub json: bool,
}

pub fn inspect(a: InspectArgs) -> anyhow::Result<()> {
    if a.recover {
        let out = a
            .out
            .clone()
            .unwrap_or_else(|| a.file.with_extension("recovered.mcap"));
        let r = read::recover(&a.file, &out)?;
        if a.json {
            println!("{}", serde_json::to_string(&r)?);
        } else {
            println!(
                "recovered {} messages on {} channels into {}{}",
                r.messages,
                r.channels,
                out.display(),
                r.input_error
                    .map(|e| format!(" (input was cut off: {e})"))
                    .unwrap_or_default()
            );
        }
        return Ok(());
    }
    let r = read::inspect(&a.file)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!("{}", r.path.display());
    println!(
        "  {} messages, {:.3} s .. {:.3} s ({:.2} s), summary: {}",
        r.messages,
        r.start_s,
        r.end_s,
        r.end_s - r.start_s,
        if r.has_summary {
            "yes"
        } else {
            "no (not finished cleanly: try --recover)"
        }
    );
    if let Some(e) = &r.error {
        println!("  reading stopped early: {e}");
    }
    println!(
        "  {:<24} {:<26} {:<9} {:>8} {:>9} {:>6} {:>9} {:>8}",
        "topic", "schema", "encoding", "count", "rate Hz", "gaps", "max gap s", "missing"
    );
    for t in &r.topics {
        println!(
            "  {:<24} {:<26} {:<9} {:>8} {:>9.2} {:>6} {:>9.3} {:>8}",
            t.topic,
            t.schema,
            t.encoding,
            t.count,
            t.rate_hz,
            t.gaps,
            t.max_interval_s,
            t.seq_missing
        );
    }
    Ok(())
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

pub fn replay(a: ReplayArgs) -> anyhow::Result<()> {
    // SAFETY: the handler only stores into an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let mut cfg = replay::ReplayConfig::new(&a.root);
    cfg.speed = if a.fast { None } else { Some(a.speed) };
    cfg.stamps = a.stamps;
    cfg.wait_for_subscribers = Duration::from_secs_f64(a.wait_s.max(0.0));
    if let Some(ts) = &a.topics {
        let topics = ts
            .iter()
            .map(|n| {
                ipc_schemas::Topic::from_name(n).with_context(|| format!("unknown topic {n:?}"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        cfg.topics = Some(topics);
    }
    let r = replay::replay(&a.file, &cfg, &STOP)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "replayed {:.2} s of recording in {:.2} s on root {}:",
            r.recorded_s, r.duration_s, a.root
        );
        for (t, n) in &r.published {
            println!("  {t:<20} {n}");
        }
    }
    Ok(())
}

pub fn plot(a: PlotArgs) -> anyhow::Result<()> {
    let s = read::series(&a.file, &a.topic, &a.field)?;
    let labelled = plot::plot_series(&s, &a.out, a.width, a.height)?;
    println!(
        "{} points of {} {} → {}{}",
        s.points.len(),
        s.topic,
        s.field,
        a.out.display(),
        if labelled {
            ""
        } else {
            " (no font found: drawn without labels; set KINO_FONT)"
        }
    );
    Ok(())
}

pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let mut cfg = bench::BenchConfig::new(a.multiplier, Duration::from_secs_f64(a.duration_s));
    cfg.keep = a.keep;
    let r = bench::run(&cfg)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "recorder at {}x real rates for {:.1} s: {:.0} bus samples/s, {:.0} MCAP messages/s, {:.2} MB/s in, \
             {:.2} MB/s to disk, CPU {:.1} % of one core, loss {:.4} %",
            r.multiplier,
            r.duration_s,
            r.messages_per_s,
            r.mcap_messages_per_s,
            r.payload_mb_per_s,
            r.file_mb_per_s,
            r.cpu_share * 100.0,
            r.loss_fraction * 100.0
        );
    }
    Ok(())
}
