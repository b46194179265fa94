//! `kino inspect`, `kino replay`, `kino plot`: thin fronts of `kino_recorder`.
use anyhow::Context;
use kino_recorder::{plot, read, replay};
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args)]
pub struct InspectArgs {
    /// The MCAP recording.
    pub file: PathBuf,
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
    /// Also publish the head camera's recorded images as camera frames (the perception process then runs on the
    /// recording as on the robot's camera).
    #[arg(long)]
    pub head_images: bool,
    /// Serve the replay to the live Foxglove view on ADDR:PORT (default 127.0.0.1:8765); the replay starts once
    /// a client connected (or after --foxglove-wait-s).
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = kino_launch::foxglove::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    /// With --foxglove: how long to wait for the first client, s.
    #[arg(long, default_value_t = 30.0)]
    pub foxglove_wait_s: f64,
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

/// `--json`: {topics: [{topic, schema, encoding, count, rate_hz, …}], start_s, end_s, …}.
pub fn inspect(a: InspectArgs, json: bool) -> anyhow::Result<()> {
    if a.recover {
        let out = a
            .out
            .clone()
            .unwrap_or_else(|| a.file.with_extension("recovered.mcap"));
        let r = read::recover(&a.file, &out)?;
        if json {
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
    if json {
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

pub fn replay(a: ReplayArgs, json: bool) -> anyhow::Result<()> {
    let stop = kino_rt::signals::install_stop_handlers();
    let mut cfg = replay::ReplayConfig::new(&a.root);
    cfg.speed = if a.fast { None } else { Some(a.speed) };
    cfg.stamps = a.stamps;
    cfg.wait_for_subscribers = Duration::from_secs_f64(a.wait_s.max(0.0));
    cfg.head_images = a.head_images;
    if let Some(ts) = &a.topics {
        let topics = ts
            .iter()
            .map(|n| {
                ipc_schemas::Topic::from_name(n).with_context(|| format!("unknown topic {n:?}"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        cfg.topics = Some(topics);
    }
    let bridge = match &a.foxglove {
        Some(addr) => {
            let b = kino_launch::foxglove::BridgeChild::start(&a.root, addr, &[])?;
            eprintln!(
                "kino replay: open {} in Foxglove; waiting for a client",
                b.url
            );
            if !b.wait_for_client(Duration::from_secs_f64(a.foxglove_wait_s.max(0.0))) {
                eprintln!(
                    "kino replay: no client after {} s; replaying anyway",
                    a.foxglove_wait_s
                );
            }
            Some(b)
        }
        None => None,
    };
    let r = replay::replay(&a.file, &cfg, stop);
    if let Some(b) = bridge {
        b.stop();
    }
    let r = r?;
    if json {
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
