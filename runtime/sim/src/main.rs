//! `sim`: a robot backend for development. `--backend kinematic` (default) runs the kinematic plant — a plant for
//! testing the planning stack and the loop's plumbing, not physics. `--backend mujoco --scene SCENE.xml` runs
//! MuJoCo physics (sim-to-sim): the `control` process drives it over the bus as it would the robot.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use ipc_schemas::source;
use kino_sim::mujoco::{MujocoBackend, MujocoBackendConfig};
use kino_sim::plant::{KinematicPlant, PlantConfig};
use kino_sim::process::{
    run_backend, run_kinematic, Backend, BackendIo, BackendReport, RunOptions,
};

#[derive(Parser, Debug)]
#[command(name = "sim", about = "KINO-RT development robot backend")]
struct Args {
    #[arg(long, default_value = "g1")]
    root: String,
    /// Backend: kinematic or mujoco.
    #[arg(long, default_value = "kinematic")]
    backend: String,
    /// MuJoCo: scene MJCF (a complete model, or a project scene with --robot).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// MuJoCo: robot MJCF for a project scene's robot slot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// MuJoCo: robot configuration TOML (armature, hold gains; runtime/sim_mujoco/scenes/*.toml).
    #[arg(long)]
    robot_config: Option<PathBuf>,
    /// MuJoCo: physics step, s (default: the model's).
    #[arg(long)]
    dt: Option<f64>,
    /// MuJoCo: publish the third-person camera on the camera topic at this rate (simulated time, Hz; 0 = off).
    #[arg(long, default_value_t = 0.0)]
    camera_hz: f64,
    /// MuJoCo: what the robot state carries: ground-truth (MuJoCo's root pose, base velocity and contacts), or
    /// robot (what the G1 measures — a MEMS IMU with noise and bias, noisy encoders — and the estimator's root
    /// pose, base velocity and contacts; the truth goes to the ground-truth topic for evaluation).
    #[arg(long, value_enum, default_value_t = Sensing::GroundTruth)]
    sensing: Sensing,
    /// MuJoCo: seed of the simulated sensors' noise and biases (--sensing robot).
    #[arg(long, default_value_t = 1)]
    sensor_seed: u64,
    /// The object's pose comes from the perception process (the head camera's AprilTags): the simulator
    /// publishes its truth on the object-truth topic (evaluation only), not on the object-state topic.
    #[arg(long)]
    perceived_object: bool,
    /// MuJoCo: also publish the G1's head camera (the D435 on the torso), at the same rate and size.
    #[arg(long)]
    head_camera: bool,
    /// MuJoCo: camera image size WIDTHxHEIGHT.
    #[arg(long, default_value = "320x240")]
    camera_size: String,
    /// One step per joint command (deterministic; as fast as the CPU allows).
    #[arg(long)]
    lockstep: bool,
    /// Lockstep never ahead of the wall clock (for a camera and perception that run on the wall clock).
    #[arg(long, requires = "lockstep")]
    paced: bool,
    /// Plant configuration (TOML, see kino_sim::PlantConfig).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Object centre and yaw: x,y,z,yaw.
    #[arg(long, value_parser = kino_robot::spec::parse_floats::<4>)]
    object: Option<[f64; 4]>,
    /// Object half-extents: hx,hy,hz.
    #[arg(long, value_parser = kino_robot::spec::parse_floats::<3>)]
    object_half: Option<[f64; 3]>,
    /// Initial root pose: x,y,yaw.
    #[arg(long, value_parser = kino_robot::spec::parse_floats::<3>)]
    start: Option<[f64; 3]>,
    #[arg(long)]
    max_steps: Option<u64>,
    /// Write the backend report as JSON to this file on exit.
    #[arg(long)]
    report_json: Option<PathBuf>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Sensing {
    GroundTruth,
    Robot,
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
    let opts = RunOptions {
        lockstep: args.lockstep,
        paced: args.paced,
        max_steps: args.max_steps,
        ..Default::default()
    };
    let report = match args.backend.as_str() {
        "kinematic" => run_kinematic_process(&args, cfg, &opts)?,
        "mujoco" => run_mujoco_process(&args, &opts)?,
        other => anyhow::bail!("unknown backend {other:?}: kinematic or mujoco"),
    };
    if let Some(p) = &args.report_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    eprintln!(
        "sim[{}]: stopped after {} steps ({} invalid commands, {} steps of backend damping)",
        args.root, report.steps, report.invalid_commands, report.backend_damping_steps
    );
    Ok(())
}

fn mode_text(lockstep: bool, dt: f64) -> String {
    if lockstep {
        ", lockstep".into()
    } else {
        format!(", real time {:.0} Hz", 1.0 / dt)
    }
}

fn run_mujoco_process(args: &Args, opts: &RunOptions) -> Result<BackendReport> {
    use kino_sim_mujoco::{MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
    let scene = args
        .scene
        .clone()
        .context("--backend mujoco needs --scene SCENE.xml")?;
    let cfg = match &args.robot_config {
        Some(p) => RobotConfig::from_file(p)?,
        None => RobotConfig::default(),
    };
    let spec = SceneSpec {
        scene: scene.clone(),
        robot: args.robot.clone(),
    };
    let mut plant = MujocoPlant::load(
        &spec,
        cfg.clone(),
        PlantOptions {
            timestep: args.dt,
            ..PlantOptions::default()
        },
    )
    .with_context(|| format!("loading {}", scene.display()))?;
    // The layout (robot start on its feet in the knees-bent stance, object pose) is placed once, before physics
    // starts; afterwards only MuJoCo's integrator moves the object.
    if args.start.is_some() || args.object.is_some() {
        let (rp, _) = plant.root_pose();
        let s = args.start.unwrap_or([rp[0], rp[1], 0.0]);
        plant
            .place(&kino_sim_mujoco::Layout {
                robot_pos: [s[0], s[1], 0.76],
                robot_yaw: s[2],
                robot_joints: Some(kino_robot::default_pose()),
                object: args.object.map(|o| ([o[0], o[1], o[2]], o[3])),
            })
            .context("placing the layout")?;
    }
    let stop = kino_rt::signals::install_stop_handlers();
    let bus = kino_bus::Bus::new(&args.root, "sim", source::SIM_MUJOCO)?;
    let mut io = BackendIo::open_with(&bus, object_topic(args))
        .context("opening the backend's bus ports")?;
    let dt = plant.timestep();
    let start_xy = {
        let (rp, _) = plant.root_pose();
        [rp[0], rp[1]]
    };
    let mut backend = MujocoBackend::new(plant, MujocoBackendConfig::default());
    if args.sensing == Sensing::Robot {
        let s = kino_sim::mujoco::RobotSensing::new(args.sensor_seed, start_xy)
            .context("the state estimator")?;
        backend.set_sensing(s);
        eprintln!(
            "sim[{}]: robot-like sensing: the state carries the IMU, the encoders and the estimator's root state; \
             the truth is on the ground-truth topic",
            args.root
        );
    }
    if args.camera_hz > 0.0 {
        let (w, h) = args
            .camera_size
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
            .filter(|(w, h)| {
                *w > 0 && *h > 0 && (*w as usize * *h as usize * 3) <= ipc_schemas::CAMERA_MAX_BYTES
            })
            .with_context(|| {
                format!(
                    "--camera-size {:?}: WIDTHxHEIGHT within 640x480",
                    args.camera_size
                )
            })?;
        let third = kino_sim_mujoco::CameraConfig {
            width: w,
            height: h,
            ..Default::default()
        };
        let mut cams = vec![third];
        if args.head_camera {
            cams.push(kino_sim_mujoco::CameraConfig {
                view: kino_sim_mujoco::CameraView::Head,
                ..third
            });
        }
        let feed = kino_sim::mujoco::CameraFeed::start(
            &args.root,
            spec.clone(),
            cfg,
            cams,
            args.camera_hz,
            dt,
        )
        .map_err(|e| anyhow::anyhow!("camera: {e}"))?;
        eprintln!(
            "sim[{}]: {} camera{} {w}x{h} at {} Hz on the camera topic",
            args.root,
            if args.head_camera {
                "third-person and head"
            } else {
                "third-person"
            },
            if args.head_camera { "s" } else { "" },
            args.camera_hz
        );
        backend.set_camera(feed);
    }
    eprintln!(
        "sim[{}]: MuJoCo {} physics, {} ({} G1 joints){}",
        args.root,
        kino_sim_mujoco::mujoco_version(),
        scene.display(),
        backend.plant().num_joints_present(),
        mode_text(args.lockstep, backend.dt())
    );
    let report = run_backend(&mut backend, &mut io, opts, stop);
    if let Some(s) = backend.sensing() {
        let c = s.counters();
        eprintln!(
            "sim[{}]: estimator: {} samples accepted, {} non-finite, {} implausible, {} stale",
            args.root, c.accepted, c.non_finite, c.implausible, c.stale
        );
    }
    if let Some(feed) = backend.take_camera() {
        match feed.finish() {
            Ok(n) => eprintln!("sim[{}]: camera published {n} frames", args.root),
            Err(e) => eprintln!("sim[{}]: camera stopped: {e}", args.root),
        }
    }
    Ok(report)
}

fn run_kinematic_process(
    args: &Args,
    cfg: PlantConfig,
    opts: &RunOptions,
) -> Result<BackendReport> {
    let stop = kino_rt::signals::install_stop_handlers();
    let bus = kino_bus::Bus::new(&args.root, "sim", source::SIM_KINEMATIC)?;
    let mut io = BackendIo::open_with(&bus, object_topic(args))
        .context("opening the backend's bus ports")?;
    let mut plant = KinematicPlant::new(cfg);
    eprintln!(
        "sim[{}]: kinematic plant (a plant for testing the planning stack, not physics){}",
        args.root,
        mode_text(args.lockstep, plant.config().dt)
    );
    Ok(run_kinematic(&mut plant, &mut io, opts, stop))
}

/// Where the simulator publishes the object's state.
fn object_topic(args: &Args) -> ipc_schemas::Topic {
    if args.perceived_object {
        ipc_schemas::Topic::ObjectTruth
    } else {
        ipc_schemas::Topic::ObjectState
    }
}
