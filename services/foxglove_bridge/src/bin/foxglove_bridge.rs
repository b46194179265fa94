//! `foxglove_bridge`: serves a bus root to the Foxglove app (see the crate docs). Prints `serving ws://ADDR` on its
//! first stdout line once clients can connect; runs until SIGINT/SIGTERM; `--json` prints the final counters.

use anyhow::{bail, Context, Result};
use kino_foxglove::{Bridge, BridgeConfig};
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

#[derive(clap::Parser)]
#[command(
    name = "foxglove_bridge",
    about = "The live Foxglove view of a bus root (WebSocket, foxglove.sdk.v1)"
)]
struct Args {
    #[arg(long, default_value = "default")]
    root: String,
    /// Address to serve on (another host than 127.0.0.1 exposes the robot's data to that network).
    #[arg(long, default_value = kino_foxglove::DEFAULT_ADDR)]
    bind: SocketAddr,
    /// The placement target x,y to draw.
    #[arg(long, value_delimiter = ',')]
    target: Option<Vec<f64>>,
    /// Frame transforms (FK) per second.
    #[arg(long, default_value_t = 30.0)]
    tf_hz: f64,
    /// Joint states (measured and commanded) per second.
    #[arg(long, default_value_t = 30.0)]
    joints_hz: f64,
    /// Object markers per second.
    #[arg(long, default_value_t = 10.0)]
    markers_hz: f64,
    /// Camera images per second (the sim publishes them with --camera-hz; the kinematic plant has none).
    #[arg(long, default_value_t = 5.0)]
    camera_hz: f64,
    /// Samples the bus → publisher queue holds (oldest dropped, counted).
    #[arg(long, default_value_t = 4096)]
    queue: usize,
    /// Frames each client's outbox holds before its oldest data frames are dropped (counted).
    #[arg(long, default_value_t = 512)]
    outbox_frames: usize,
    /// MiB each client's outbox holds.
    #[arg(long, default_value_t = 16)]
    outbox_mib: usize,
    /// CPUs this process may use (comma-separated); default: leave the affinity alone.
    #[arg(long, value_delimiter = ',')]
    cpus: Option<Vec<usize>>,
    #[arg(long, default_value_t = 19)]
    nice: i32,
    /// Write the counters here every second (JSON).
    #[arg(long)]
    stats_json: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    seconds: Option<f64>,
    /// Print the final counters as JSON.
    #[arg(long)]
    json: bool,
    /// Write the URDF the view serves (the project's G1 description with primitive visuals) to FILE and exit.
    #[arg(long, value_name = "FILE")]
    write_urdf: Option<PathBuf>,
}

fn main() -> Result<()> {
    let a = <Args as clap::Parser>::parse();
    if let Some(p) = &a.write_urdf {
        let urdf = kino_viz::urdf(&kino_robot::Model::g1());
        std::fs::write(p, urdf).with_context(|| format!("writing {}", p.display()))?;
        return Ok(());
    }
    let mut cfg = BridgeConfig::new(&a.root);
    cfg.bind = a.bind;
    cfg.target = match a.target.as_deref() {
        None => None,
        Some([x, y]) if x.is_finite() && y.is_finite() => Some([*x, *y]),
        Some(t) => bail!("--target takes x,y (finite), got {t:?}"),
    };
    cfg.rates.tf_hz = a.tf_hz;
    cfg.rates.joints_hz = a.joints_hz;
    cfg.rates.markers_hz = a.markers_hz;
    cfg.rates.camera_hz = a.camera_hz;
    cfg.queue_capacity = a.queue;
    cfg.outbox.frames = a.outbox_frames;
    cfg.outbox.bytes = a.outbox_mib << 20;
    cfg.cpus = a.cpus;
    cfg.nice = a.nice;
    cfg.stats_path = a.stats_json;
    let stop = kino_rt::signals::install_stop_handlers();
    let bridge = Bridge::start(cfg).with_context(|| format!("serving root {:?}", a.root))?;
    println!("serving ws://{}", bridge.addr());
    std::io::stdout().flush()?;
    eprintln!(
        "foxglove_bridge[{}]: open ws://{} in Foxglove (layout: services/foxglove_bridge/layout/kino.json)",
        a.root,
        bridge.addr()
    );
    let t0 = Instant::now();
    while !stop.load(Ordering::SeqCst) && a.seconds.is_none_or(|s| t0.elapsed().as_secs_f64() < s) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let stats = bridge.stop();
    if a.json {
        println!("{}", serde_json::to_string(&stats)?);
    }
    eprintln!(
        "foxglove_bridge[{}]: {} messages published, {} data frames dropped for slow clients, {} bus samples dropped",
        a.root,
        stats.published.values().sum::<u64>(),
        stats.outbox.frames_dropped,
        stats.bus_queue_drops
    );
    Ok(())
}
