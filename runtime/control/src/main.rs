//! `control`: the 500 Hz policy/PD loop process.
//!
//! Start-up: parse configuration, open the bus (refusing services that could block), build the controllers, then
//! on the loop thread set CPU affinity, SCHED_FIFO and mlockall, prefault the stack, and run. A refused real-time
//! setting is reported and the loop continues, flagged (`rt_ok = 0` in its status). Mode changes are logged by the
//! main thread, never by the loop.

#[global_allocator]
static ALLOC: kino_rt::CountingAlloc = kino_rt::CountingAlloc;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use ipc_schemas::source;
use kino_control::run::{LoopOptions, LoopStats};
use kino_control::{ControlConfig, ControlCore, LoopIo};

#[derive(Parser, Debug)]
#[command(name = "control", about = "KINO-RT 500 Hz control loop")]
struct Args {
    /// Bus root (separates robots and test runs).
    #[arg(long, default_value = "g1")]
    root: String,
    /// Control configuration (TOML); defaults are documented in kino_control::ControlConfig.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Tick once per new robot state (deterministic runs against a lockstep backend).
    #[arg(long)]
    lockstep: bool,
    /// CPU to pin the loop thread to.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority of the loop thread (0 = stay SCHED_OTHER).
    #[arg(long, default_value_t = 80)]
    priority: i32,
    /// Skip mlockall.
    #[arg(long)]
    no_mlock: bool,
    /// Stop after this many ticks.
    #[arg(long)]
    max_ticks: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long)]
    seconds: Option<f64>,
    /// Write the final loop report as JSON to this file.
    #[arg(long)]
    report_json: Option<PathBuf>,
    /// Stay in damping until told otherwise (no automatic stand-up).
    #[arg(long)]
    no_standup: bool,
    /// A policy (ONNX with its metadata) entered after stand-up; without it the loop holds / follows keyframe poses.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// The policy's contract as a separate JSON (e.g. weights/unitree_g1_walking.json for the released policy).
    #[arg(long, requires = "policy")]
    policy_contract: Option<PathBuf>,
    /// Gains of the joints the policy holds (not drives), overriding the contract's: FRAGMENT=KP/KD[,…], either
    /// gain may be left empty (`waist=/15`: every joint whose name contains "waist" gets kd 15).
    #[arg(long, requires = "policy")]
    held_gains: Option<String>,
    /// Realise keyframe goals (pick, lift, place, release, stand) with the whole-body keyframe controller
    /// (kino_wbc); with --policy the policy walks the path goals and the controller takes over when the robot
    /// stands still on both feet.
    #[arg(long)]
    wbc: bool,
}

/// Parses `--held-gains` (`kino_robot::spec`'s one parser): at least one joint-name fragment with kp and/or kd.
fn parse_held_gains(spec: &str) -> Result<Vec<kino_robot::spec::GainOverride>> {
    let out = kino_robot::spec::parse_gain_overrides(spec).context("--held-gains")?;
    anyhow::ensure!(!out.is_empty(), "--held-gains {spec:?} names no joint");
    Ok(out)
}

fn main() -> Result<()> {
    let args = Args::parse();
    let mut cfg = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            ControlConfig::from_toml(&text, &p.display().to_string())?
        }
        None => ControlConfig::default(),
    };
    if args.no_standup {
        cfg.auto_standup = false;
    }
    cfg.resolve().with_context(|| match &args.config {
        Some(p) => format!("invalid control configuration {}", p.display()),
        None => "invalid control configuration".into(),
    })?;
    let policy = match &args.policy {
        Some(onnx) => {
            let p = match &args.policy_contract {
                Some(c) => kino_policy::Policy::load_with_contract(
                    onnx,
                    c,
                    kino_policy::LoadOptions::default(),
                ),
                None => kino_policy::Policy::load(onnx),
            }
            .with_context(|| format!("loading policy {}", onnx.display()))?;
            let mut p = p;
            if let Some(spec) = &args.held_gains {
                for g in parse_held_gains(spec)? {
                    let (frag, kp, kd) =
                        (g.pattern, g.kp.map(|v| v as f32), g.kd.map(|v| v as f32));
                    let n = p.override_held_gains(&frag, kp, kd);
                    anyhow::ensure!(
                        n > 0,
                        "--held-gains: no joint held by the policy's contract matches {frag:?}"
                    );
                    eprintln!(
                        "control[{}]: held gains of {n} {frag:?} joint(s): kp {kp:?} kd {kd:?}",
                        args.root
                    );
                }
            }
            eprintln!("control[{}]: policy {} loaded", args.root, onnx.display());
            Some(kino_control::policy::PolicyAdapter::new(
                kino_policy::PolicyController::new(p),
                kino_control::policy::VelocityLimits::default(),
            ))
        }
        None => None,
    };
    let wbc = if args.wbc {
        let k = kino_wbc::KeyframeController::new(
            kino_robot::Model::g1(),
            kino_wbc::WbcConfig::default(),
        )
        .context("building the whole-body controller")?;
        eprintln!(
            "control[{}]: whole-body keyframe controller for keyframe goals",
            args.root
        );
        Some(kino_control::wbc::WbcAdapter::new(k, cfg.rate_hz))
    } else {
        None
    };
    let rate_hz = cfg.rate_hz;
    let stop = kino_rt::signals::install_stop_handlers();
    let max_ticks = match (args.max_ticks, args.seconds) {
        (Some(n), _) => Some(n),
        (None, Some(s)) => Some((s * cfg.rate_hz).round() as u64),
        _ => None,
    };
    let rt_cfg = kino_rt::RtConfig {
        cpu: args.cpu,
        fifo_priority: (args.priority > 0).then_some(args.priority),
        mlockall: !args.no_mlock,
        prefault_stack_bytes: 256 * 1024,
    };
    let (events_tx, mut events_rx) = rtrb::RingBuffer::new(256);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<String, String>>();
    let root = args.root.clone();
    let lockstep = args.lockstep;
    let cfg2 = cfg.clone();
    let loop_thread = std::thread::Builder::new()
        .name("control-loop".into())
        .stack_size(1024 * 1024)
        .spawn(
            move || -> Result<(kino_control::LoopReport, kino_rt::RtReport), String> {
                let bus = kino_bus::Bus::new(&root, "control", source::CONTROL)
                    .map_err(|e| e.to_string())?;
                let mut io = LoopIo::open(&bus).map_err(|e| e.to_string())?;
                let mut core = {
                    let policy: Option<Box<dyn kino_control::Controller>> =
                        policy.map(|p| Box::new(p) as Box<dyn kino_control::Controller>);
                    let policy: Option<Box<dyn kino_control::Controller>> = match (policy, wbc) {
                        (Some(p), Some(w)) => Some(Box::new(
                            kino_control::wbc::ManipulationSwitch::new(p, w, rate_hz),
                        )),
                        (None, Some(w)) => Some(Box::new(w)),
                        (p, None) => p,
                    };
                    ControlCore::new(&cfg2, policy, Some(events_tx)).map_err(|e| e.to_string())?
                };
                let rt = kino_rt::apply(&rt_cfg);
                let _ = ready_tx.send(Ok(rt.describe()));
                let mut stats = LoopStats::default();
                let opts = LoopOptions {
                    lockstep,
                    max_ticks,
                    rt_ok: rt.all_granted(),
                };
                kino_control::run_loop(&mut core, &mut io, &mut stats, &opts, stop);
                Ok((stats.report(&core), rt))
            },
        )
        .context("spawning the loop thread")?;

    match ready_rx.recv_timeout(Duration::from_secs(10)) {
        Ok(Ok(desc)) => eprintln!("control[{}]: real-time setup: {desc}", args.root),
        Ok(Err(e)) => anyhow::bail!(e),
        Err(_) => {}
    }
    eprintln!(
        "control[{}]: running at {} Hz{}",
        args.root,
        cfg.rate_hz,
        if lockstep { " (lockstep)" } else { "" }
    );
    // Log mode transitions off the real-time thread.
    while !loop_thread.is_finished() {
        while let Ok(ev) = events_rx.pop() {
            eprintln!(
                "control[{}]: tick {}: {} -> {} ({})",
                args.root,
                ev.tick,
                ev.from.name(),
                ev.to.name(),
                ev.reason_name()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    while let Ok(ev) = events_rx.pop() {
        eprintln!(
            "control[{}]: tick {}: {} -> {} ({})",
            args.root,
            ev.tick,
            ev.from.name(),
            ev.to.name(),
            ev.reason_name()
        );
    }
    let (report, rt) = loop_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))?
        .map_err(|e| anyhow::anyhow!(e))
        .context("control start-up failed")?;
    let json = serde_json::json!({ "loop": report, "rt": rt });
    if let Some(p) = &args.report_json {
        std::fs::write(p, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    eprintln!(
        "control[{}]: stopped after {} ticks ({} overruns, {} allocations in the loop, {} grasps lost)",
        args.root, report.ticks, report.overruns, report.allocations_in_loop, report.grasps_lost
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_held_gains;

    #[test]
    fn held_gain_overrides_need_at_least_one_joint_and_refuse_malformed_values() {
        let g = parse_held_gains("waist=/15, shoulder=80/2").unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(
            (g[0].pattern.as_str(), g[0].kp, g[0].kd),
            ("waist", None, Some(15.0))
        );
        for bad in ["waist", "waist=-1/2", "", " , "] {
            assert!(parse_held_gains(bad).is_err(), "{bad:?} accepted");
        }
    }
}
