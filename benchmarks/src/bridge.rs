//! `kino bench bridge`: LowState in → LowCmd out on loopback DDS with the Python Cyclone DDS peer playing the robot.
//!
//! Two phases in one run, each against a fresh peer on its own domain:
//! - `dds_only`: a DDS echo (no bus, no safety) answering every LowState with a LowCmd carrying its tick;
//! - `through_bridge`: the bridge (the same code as the `g1_bridge` binary, run in this process) with the `control`
//!   process on the bus: each LowState is decoded, CRC-checked, published on the bus, answered with a LowCmd built
//!   from control's latest joint command through the safety layer, traced with the LowState's tick.
//!
//! The peer timestamps each LowState just before writing it and each LowCmd when it takes it (same CLOCK_MONOTONIC),
//! so both phases carry the same peer-side overhead and `added_p99_us` is what the bridge adds. The command reaching
//! the robot was computed by control from the previous state (the bridge never waits for control).

use kino_g1_bridge::bridge::{run_echo, Bridge, KinoBus};
use kino_g1_bridge::config::BridgeConfig;
use kino_g1_bridge::dds::{cyclone_config_xml, DdsTransport};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{0}")]
    Setup(String),
    #[error("the Python peer failed: {0}")]
    Peer(String),
    #[error(transparent)]
    Bridge(#[from] kino_g1_bridge::bridge::BridgeError),
    #[error(transparent)]
    Dds(#[from] kino_g1_bridge::dds::DdsError),
    #[error("io: {0}")]
    Io(#[from] std::io::Error),
}

pub struct BenchOptions {
    /// LowState streaming time per phase, s (plus ~1.5 s discovery).
    pub seconds: f64,
    /// Path of the `control` binary; `None` looks next to the running executable.
    pub control_bin: Option<PathBuf>,
}

fn workspace_root() -> PathBuf {
    std::env::var_os("KINO_ROOT")
        .map(PathBuf::from)
        .unwrap_or_else(kino_launch::scenario::checkout_dir)
}

fn python() -> Result<PathBuf, BenchError> {
    let p = std::env::var_os("KINO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".venv/bin/python"));
    if p.exists() {
        Ok(p)
    } else {
        Err(BenchError::Setup(format!(
            "Python with cyclonedds not found at {}: run tools/setup",
            p.display()
        )))
    }
}

fn peer_script() -> Result<PathBuf, BenchError> {
    let p = workspace_root().join("services/g1_bridge/tests/peer/g1_peer.py");
    if p.exists() {
        Ok(p)
    } else {
        Err(BenchError::Setup(format!(
            "peer script missing at {}",
            p.display()
        )))
    }
}

fn control_bin(opt: &Option<PathBuf>) -> Result<PathBuf, BenchError> {
    let p = match opt {
        Some(p) => p.clone(),
        None => match std::env::var_os("KINO_CONTROL_BIN") {
            Some(p) => PathBuf::from(p),
            None => std::env::current_exe()?
                .parent()
                .map(|d| d.join("control"))
                .unwrap_or_default(),
        },
    };
    if p.exists() {
        Ok(p)
    } else {
        Err(BenchError::Setup(format!(
            "control binary not found at {}: build it (cargo build -p kino_control) or pass --control-bin",
            p.display()
        )))
    }
}

struct PeerRun {
    child: Child,
    log: PathBuf,
}

fn start_peer(domain: u32, seconds: f64, tmp: &Path) -> Result<PeerRun, BenchError> {
    let log = tmp.join(format!("bench_peer_{domain}.jsonl"));
    let child = Command::new(python()?)
        .arg(peer_script()?)
        .args([
            "--domain",
            &domain.to_string(),
            "--duration",
            &(seconds + 1.5).to_string(),
            "--log",
        ])
        .arg(&log)
        .env("CYCLONEDDS_URI", cyclone_config_xml("lo"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    Ok(PeerRun { child, log })
}

fn finish_peer(p: PeerRun) -> Result<Value, BenchError> {
    let out = p.child.wait_with_output()?;
    let _ = std::fs::remove_file(&p.log);
    if !out.status.success() {
        return Err(BenchError::Peer(
            String::from_utf8_lossy(&out.stderr).to_string(),
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or(""))
        .map_err(|e| BenchError::Peer(format!("{e}: {text}")))
}

/// A quantile of sorted samples; NaN for none (no sample arrived).
fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        f64::NAN
    } else {
        crate::stats::quantile(sorted, q)
    }
}

fn latency_stats(summary: &Value) -> Value {
    let mut v: Vec<f64> = summary["latency_us"]
        .as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default();
    v.sort_by(|a, b| a.total_cmp(b));
    let r1 = |x: f64| (x * 10.0).round() / 10.0;
    json!({
        "p50_us": r1(percentile(&v, 0.5)),
        "p99_us": r1(percentile(&v, 0.99)),
        "max_us": r1(v.last().copied().unwrap_or(f64::NAN)),
        "samples": v.len(),
        "lowstate_sent": summary["lowstate_sent"],
    })
}

fn domain_for(phase: u32) -> u32 {
    1 + (std::process::id()
        .wrapping_mul(7)
        .wrapping_add(100 + phase * 53))
        % 230
}

/// Runs both phases and returns the report object.
pub fn run(opts: &BenchOptions) -> Result<Value, BenchError> {
    let tmp = std::env::temp_dir();
    let control = control_bin(&opts.control_bin)?;

    // Phase 1: the DDS round trip alone.
    let d1 = domain_for(1);
    let mut cfg = BridgeConfig::default();
    cfg.dds.domain_id = d1;
    cfg.dds.interface = Some("lo".into());
    let stop = Arc::new(AtomicBool::new(false));
    let echo = {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        std::thread::spawn(move || -> Result<u64, BenchError> {
            let mut dds = DdsTransport::new(&cfg.dds)?;
            Ok(run_echo(&mut dds, &stop, cfg.safety.damping_kd)?)
        })
    };
    let peer = start_peer(d1, opts.seconds, &tmp)?;
    let dds_summary = finish_peer(peer);
    stop.store(true, Ordering::Relaxed);
    echo.join()
        .map_err(|_| BenchError::Setup("echo thread panicked".into()))??;
    let dds_summary = dds_summary?;

    // Phase 2: through the bridge with control on the bus.
    let d2 = domain_for(2);
    let root = format!("bench_bridge_{}", std::process::id());
    let mut control_child = Command::new(&control)
        .args([
            "--root",
            &root,
            "--priority",
            "0",
            "--no-mlock",
            "--seconds",
            &(opts.seconds + 6.0).to_string(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let mut cfg = BridgeConfig::default();
    cfg.dds.domain_id = d2;
    cfg.dds.interface = Some("lo".into());
    cfg.bus.root = root;
    cfg.safety.trace_in_reserve = true;
    let stop = Arc::new(AtomicBool::new(false));
    let bridge = {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        std::thread::spawn(
            move || -> Result<kino_g1_bridge::bridge::BridgeStats, BenchError> {
                let dds = DdsTransport::new(&cfg.dds)?;
                let bus = KinoBus::open(&cfg.bus.root, "g1_bridge_bench")?;
                let mut b = Bridge::new(cfg, dds, bus, Box::new(|_| {}));
                b.wait_for_robot(Some(Duration::from_secs(20)), &stop)?;
                Ok(b.run(&stop, Duration::from_millis(10))?)
            },
        )
    };
    let peer = start_peer(d2, opts.seconds, &tmp)?;
    let bridge_summary = finish_peer(peer);
    stop.store(true, Ordering::Relaxed);
    let stats = bridge
        .join()
        .map_err(|_| BenchError::Setup("bridge thread panicked".into()));
    let _ = control_child.kill();
    let _ = control_child.wait();
    // The killed control process cannot remove the root; its bridge node has gone already.
    kino_bus::remove_root(&cfg.bus.root);
    let stats = stats??;
    let bridge_summary = bridge_summary?;

    let dds_only = latency_stats(&dds_summary);
    let through = latency_stats(&bridge_summary);
    let added = through["p99_us"].as_f64().unwrap_or(f64::NAN)
        - dds_only["p99_us"].as_f64().unwrap_or(f64::NAN);
    // The median is what noise cannot move much on this VM; the p99 of either phase is mostly host stalls.
    let added_p50 = through["p50_us"].as_f64().unwrap_or(f64::NAN)
        - dds_only["p50_us"].as_f64().unwrap_or(f64::NAN);
    let n = |v: &Value, k: &str| v[k].as_u64().unwrap_or(0);
    Ok(json!({
        "dds_only": dds_only,
        "through_bridge": through,
        "added_p50_us": (added_p50 * 10.0).round() / 10.0,
        "added_p99_us": (added * 10.0).round() / 10.0,
        "added_p99_goal_us": 50.0,
        "commands_crc_ok": n(&dds_summary, "crc_ok") + n(&bridge_summary, "crc_ok"),
        "commands_crc_bad": n(&dds_summary, "crc_bad") + n(&bridge_summary, "crc_bad"),
        "field_errors": n(&dds_summary, "field_errors") + n(&bridge_summary, "field_errors"),
        "bridge": {
            "lowstate_ok": stats.lowstate_ok,
            "lowstate_bad_crc": stats.lowstate_bad_crc,
            "lowcmd_sent": stats.lowcmd_sent,
            "commands_forwarded": stats.safety.commands_forwarded,
            "damping_ticks": stats.safety.damping_ticks,
        },
        "transport": "Cyclone DDS (cyclonedds 3.0.2, C 11.0.0) on lo; peer: Python cyclonedds 11.0.1",
        "rate_hz": 500,
    }))
}
