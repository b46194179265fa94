//! The `recorder` process: records every topic of a bus root into one MCAP file in `--out`, prints the file's
//! path on start, finishes the file cleanly on SIGINT/SIGTERM, and exits non-zero with the reason when the
//! recording cannot start or stops on its own (disk full, unwritable file).

use anyhow::Context;
use clap::Parser;
use kino_recorder::sink::{Compression, DerivedRates, FileOptions};
use kino_recorder::RecorderConfig;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "recorder",
    about = "Record every KINO-RT bus topic into an MCAP file"
)]
struct Args {
    /// Bus root to record.
    #[arg(long, default_value = "default")]
    root: String,
    /// Run directory the file goes into (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// File name inside --out (default kino-<root>-<unix secs>-<pid>.mcap).
    #[arg(long)]
    name: Option<String>,
    /// CPUs the recorder may run on (comma-separated; keep the control core out).
    #[arg(long, value_delimiter = ',')]
    cpus: Option<Vec<usize>>,
    #[arg(long, value_enum, default_value_t = Compression::Zstd)]
    compression: Compression,
    /// Poll period of the subscriptions, µs.
    #[arg(long, default_value_t = 50)]
    poll_us: u64,
    /// FK transforms rate, Hz (0 = none).
    #[arg(long, default_value_t = 50.0)]
    tf_hz: f64,
    /// Camera image rate, Hz (frames a VLM request refers to are always written).
    #[arg(long, default_value_t = 2.0)]
    camera_hz: f64,
    /// Print the final statistics as JSON on exit.
    #[arg(long)]
    json: bool,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP.store(true, Ordering::SeqCst);
}

fn install_signal_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores into an atomic; sigaction gets a zeroed, valid struct.
        unsafe {
            let mut sa: libc::sigaction = core::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, core::ptr::null_mut());
        }
    }
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    install_signal_handlers();
    let mut cfg = RecorderConfig::new(&a.root, &a.out);
    cfg.file_name = a.name;
    cfg.cpus = a.cpus;
    cfg.poll_period = Duration::from_micros(a.poll_us);
    cfg.file = FileOptions {
        compression: a.compression,
        ..FileOptions::default()
    };
    cfg.rates = DerivedRates {
        tf_hz: a.tf_hz,
        camera_hz: a.camera_hz,
        ..DerivedRates::default()
    };
    let summary = kino_recorder::run(cfg, &STOP, |p| {
        println!("recording {}", p.display());
    })
    .context("recorder")?;
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    if let Some(f) = &summary.stats.failure {
        anyhow::bail!("recording {} stopped early: {f}", summary.path.display());
    }
    eprintln!(
        "recorder: finished {} ({} messages)",
        summary.path.display(),
        summary.stats.messages
    );
    Ok(())
}
