//! `g1_bridge`: the Unitree G1 over Unitree DDS ⇄ the KINO bus, with the hardware safety layer.
//!
//! Exit status: 0 after SIGINT/SIGTERM (damping sent before exit), 2 when the robot is refused (wrong
//! `mode_machine`, nothing sent), 1 on other errors.

use anyhow::Context;
use clap::Parser;
use kino_g1_bridge::bridge::{run_echo, Bridge, BridgeError, KinoBus};
use kino_g1_bridge::config::BridgeConfig;
use kino_g1_bridge::dds::DdsTransport;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

#[derive(Parser)]
#[command(
    about = "Unitree G1 bridge: rt/lowstate → bus robot state, bus joint command → rt/lowcmd, with safety"
)]
struct Args {
    /// TOML configuration (see docs/G1_BRINGUP.md); defaults are for the real robot on domain 0.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override dds.domain_id.
    #[arg(long)]
    domain: Option<u32>,
    /// Override dds.interface (e.g. enp3s0 on the robot, lo for a simulator).
    #[arg(long)]
    interface: Option<String>,
    /// Override bus.root.
    #[arg(long)]
    bus_root: Option<String>,
    /// Give up when no valid LowState arrives within this many seconds (default: wait forever).
    #[arg(long)]
    startup_timeout_s: Option<f64>,
    /// Stop by itself after this many seconds (tests, benchmarks).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Override safety.trace_in_reserve (LowState tick and command seq into LowCmd.reserve[0..2]).
    #[arg(long)]
    trace: bool,
    /// Run only the DDS echo (no bus, no safety layer): the benchmark's DDS baseline. Never on a robot.
    #[arg(long)]
    echo: bool,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

/// Real-time settings through `kino_rt` (the control loop's own facilities); a refused request is reported and the
/// bridge carries on (a development machine may refuse).
fn apply_rt(cfg: &kino_g1_bridge::config::RtConfig) {
    let report = kino_rt::apply(&kino_rt::RtConfig {
        cpu: cfg.cpu,
        fifo_priority: (cfg.fifo_priority > 0).then_some(cfg.fifo_priority),
        mlockall: cfg.mlockall,
        prefault_stack_bytes: 0,
    });
    if !report.all_granted() {
        eprintln!("g1_bridge: real-time settings: {}", report.describe());
    }
}

fn main() {
    match real_main() {
        Ok(()) => {}
        Err(e) => {
            eprintln!("g1_bridge: error: {e:#}");
            let refused = e
                .downcast_ref::<BridgeError>()
                .is_some_and(|b| matches!(b, BridgeError::WrongRobot { .. }));
            std::process::exit(if refused { 2 } else { 1 });
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut cfg = match &args.config {
        Some(p) => BridgeConfig::load(p)?,
        None => BridgeConfig::default(),
    };
    if let Some(d) = args.domain {
        cfg.dds.domain_id = d;
    }
    if let Some(i) = &args.interface {
        cfg.dds.interface = Some(i.clone());
    }
    if let Some(r) = &args.bus_root {
        cfg.bus.root = r.clone();
    }
    if args.trace {
        cfg.safety.trace_in_reserve = true;
    }
    cfg.validate()?;
    if args.print_config {
        print!("{}", toml::to_string_pretty(&cfg)?);
        return Ok(());
    }
    let stop = kino_rt::signals::install_stop_handlers();
    if let Some(d) = args.duration_s {
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(d));
            stop.store(true, Ordering::Relaxed);
        });
    }

    let mut dds = DdsTransport::new(&cfg.dds).context("starting DDS")?;
    if args.echo {
        let n = run_echo(&mut dds, stop, cfg.safety.damping_kd)?;
        eprintln!("g1_bridge: echo answered {n} LowState frames");
        return Ok(());
    }
    let bus = KinoBus::open(&cfg.bus.root, &cfg.bus.node_name).context("opening the bus")?;
    apply_rt(&cfg.rt);
    let mut bridge = Bridge::new(cfg, dds, bus, Box::new(|m| eprintln!("g1_bridge: {m}")));
    bridge.wait_for_robot(args.startup_timeout_s.map(Duration::from_secs_f64), stop)?;
    let stats = bridge.run(stop, Duration::from_millis(100))?;
    eprintln!("g1_bridge: stats {stats:?}");
    Ok(())
}
