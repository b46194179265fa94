//! `sim`: a robot backend for development. `--backend kinematic` (default) runs the kinematic plant — a plant for
//! testing the planning stack and the loop's plumbing, not physics.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use ipc_schemas::source;
use kino_sim::plant::{KinematicPlant, PlantConfig};
use kino_sim::process::{run_kinematic, BackendIo, RunOptions};

#[derive(Parser, Debug)]
#[command(name = "sim", about = "KINO-RT development robot backend")]
struct Args {
    #[arg(long, default_value = "g1")]
    root: String,
    /// Backend: kinematic.
    #[arg(long, default_value = "kinematic")]
    backend: String,
    /// One step per joint command (deterministic; as fast as the CPU allows).
    #[arg(long)]
    lockstep: bool,
    /// Plant configuration (TOML, see kino_sim::PlantConfig).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Object centre and yaw: x,y,z,yaw.
    #[arg(long, value_parser = parse_floats::<4>)]
    object: Option<[f64; 4]>,
    /// Object half-extents: hx,hy,hz.
    #[arg(long, value_parser = parse_floats::<3>)]
    object_half: Option<[f64; 3]>,
    /// Initial root pose: x,y,yaw.
    #[arg(long, value_parser = parse_floats::<3>)]
    start: Option<[f64; 3]>,
    #[arg(long)]
    max_steps: Option<u64>,
    /// Write the backend report as JSON to this file on exit.
    #[arg(long)]
    report_json: Option<PathBuf>,
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?}: {e}")))
        .collect::<Result<_, _>>()?;
    if v.len() != N || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "expected {N} finite comma-separated numbers, got {s:?}"
        ));
    }
    let mut a = [0.0; N];
    a.copy_from_slice(&v);
    Ok(a)
}

fn main() -> Result<()> {
    let args = Args::parse();
    let mut cfg = match &args.config {
        Some(p) => toml::from_str::<PlantConfig>(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("parsing {}", p.display()))?,
        None => PlantConfig::default(),
    };
    if let Some(o) = args.object {
        cfg.object_pos = [o[0], o[1], o[2]];
        cfg.object_yaw = o[3];
    }
    if let Some(h) = args.object_half {
        cfg.object_half_extents = h;
    }
    if let Some(s) = args.start {
        cfg.root_start = [s[0], s[1], cfg.root_start[2], s[2]];
    }
    if args.backend != "kinematic" {
        anyhow::bail!("unknown backend {:?}: this build provides 'kinematic' (MuJoCo runs through `kino sim`)", args.backend);
    }
    let stop = kino_rt::signals::install_stop_handlers();
    let bus = kino_bus::Bus::new(&args.root, "sim", source::SIM_KINEMATIC)?;
    let mut io = BackendIo::open(&bus).context("opening the backend's bus ports")?;
    let mut plant = KinematicPlant::new(cfg);
    eprintln!(
        "sim[{}]: kinematic plant (a plant for testing the planning stack, not physics){}",
        args.root,
        if args.lockstep {
            ", lockstep"
        } else {
            ", real time 500 Hz"
        }
    );
    let opts = RunOptions {
        lockstep: args.lockstep,
        max_steps: args.max_steps,
        ..Default::default()
    };
    let report = run_kinematic(&mut plant, &mut io, &opts, stop);
    if let Some(p) = &args.report_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    eprintln!(
        "sim[{}]: stopped after {} steps ({} invalid commands)",
        args.root, report.steps, report.invalid_commands
    );
    Ok(())
}
