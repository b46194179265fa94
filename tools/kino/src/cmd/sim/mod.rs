//! `kino sim walk`, `kino sim render`, `kino sim bus-walk`: MuJoCo sim-to-sim. Thin: the logic is in
//! kino_sim (walk), kino_sim_mujoco (camera) and kino_launch (the bus walk).

mod bus_walk;

use anyhow::{bail, Context};
use clap::builder::TypedValueParser;
use kino_policy::{LoadOptions, Policy};
use kino_sim::walk::{run_schedule, Segment, Walker};
use kino_sim_mujoco::{
    camera, Armature, Camera, CameraConfig, Mode, MujocoPlant, PlantOptions, RobotConfig, SceneSpec,
};
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum SimCmd {
    /// Walk a velocity-commanded policy in MuJoCo and report whether it fell and how far it went.
    Walk(WalkArgs),
    /// Render a camera image of a scene (the third-person view, or the head camera) to a PNG.
    Render(RenderArgs),
    /// The `sim` process (MuJoCo backend) driven by the `control` process over the bus, the policy walking to a
    /// goal pose; optionally with the fault helpers running beside it.
    BusWalk(bus_walk::Args),
}

/// The scene files: the model, the robot for a project scene, the robot configuration.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// Scene MJCF: a complete model, or a project scene (runtime/sim_mujoco/scenes/) together with --robot.
    #[arg(long)]
    pub model: PathBuf,
    /// Robot MJCF to put into a project scene's `robot` model slot.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Robot configuration TOML (armature, hold gains), e.g. runtime/sim_mujoco/scenes/g1_29dof.toml.
    #[arg(long)]
    pub robot_config: Option<PathBuf>,
}

/// Scene, robot and robot configuration, and overrides of the configuration.
#[derive(clap::Args, Debug, Clone)]
pub struct SceneArgs {
    #[command(flatten)]
    files: ModelArgs,
    /// Armature source, overriding the configuration.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(["model", "joint_table"])
        .map(|s| if s == "model" { Armature::Model } else { Armature::JointTable }))]
    armature: Option<Armature>,
    /// Hold-gain overrides for joints the policy does not drive: PATTERN=KP/KD[,…] (`waist=/15`).
    #[arg(long)]
    hold_gains: Option<String>,
    /// Physics step, s (default: the model's).
    #[arg(long)]
    dt: Option<f64>,
}

impl SceneArgs {
    fn load(&self) -> anyhow::Result<MujocoPlant> {
        let f = &self.files;
        let mut cfg = match &f.robot_config {
            Some(p) => RobotConfig::from_file(p)?,
            None => RobotConfig::default(),
        };
        if let Some(a) = self.armature {
            cfg.armature = a;
        }
        if let Some(h) = &self.hold_gains {
            cfg.apply_hold_spec(h)?;
        }
        let scene = SceneSpec {
            scene: f.model.clone(),
            robot: f.robot.clone(),
        };
        let opts = PlantOptions {
            timestep: self.dt,
            ..PlantOptions::default()
        };
        MujocoPlant::load(&scene, cfg, opts)
            .with_context(|| format!("loading {}", f.model.display()))
    }
}

#[derive(clap::Args, Debug)]
pub struct WalkArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Policy ONNX file.
    #[arg(long)]
    policy: PathBuf,
    /// Policy contract JSON (e.g. weights/unitree_g1_walking.json).
    #[arg(long)]
    meta: PathBuf,
    /// Velocity command vx,vy,wz (m/s, m/s, rad/s).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    command: Vec<f64>,
    /// Seconds to walk with the command.
    #[arg(long)]
    seconds: f64,
    /// Then command zero for this many seconds.
    #[arg(long)]
    then_stop: Option<f64>,
    /// One physics step per command tick, as fast as the CPU allows (default: paced to the wall clock).
    #[arg(long)]
    lockstep: bool,
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 320)]
    width: u32,
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Seconds of physics (robot held by its hold gains) before the frame.
    #[arg(long, default_value_t = 0.0)]
    settle: f64,
    /// The third-person view, or the G1's head camera.
    #[arg(long, value_enum, default_value_t = View::ThirdPerson)]
    view: View,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum View {
    ThirdPerson,
    Head,
}

pub fn run(c: SimCmd, json: bool) -> anyhow::Result<()> {
    match c {
        SimCmd::Walk(a) => walk(a, json),
        SimCmd::Render(a) => render(a),
        SimCmd::BusWalk(a) => bus_walk::run(a, json),
    }
}

fn walk(a: WalkArgs, json: bool) -> anyhow::Result<()> {
    let [vx, vy, wz]: [f64; 3] = a
        .command
        .as_slice()
        .try_into()
        .context("--command takes vx,vy,wz")?;
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        bail!("--seconds must be positive");
    }
    let plant = a.scene.load()?;
    let policy = Policy::load_with_contract(&a.policy, &a.meta, LoadOptions::default())
        .with_context(|| format!("loading policy {}", a.policy.display()))?;
    let mut walker = Walker::new(plant, policy)?;
    let mut schedule = vec![Segment {
        seconds: a.seconds,
        command: [vx, vy, wz],
    }];
    if let Some(s) = a.then_stop {
        schedule.push(Segment {
            seconds: s,
            command: [0.0; 3],
        });
    }
    let mode = if a.lockstep {
        Mode::Lockstep
    } else {
        Mode::RealTime
    };
    let r = run_schedule(&mut walker, &schedule, mode);
    if json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "fell {} | pelvis z ≥ {:.3} m | tilt ≤ {:.1}° | displacement ({:.2}, {:.2}) m | yaw {:+.2} rad | {} steps, {:.1}× real time",
            r.fell, r.min_pelvis_z_m, r.max_tilt_deg, r.displacement_m[0], r.displacement_m[1], r.yaw_change_rad, r.steps, r.realtime_factor
        );
    }
    Ok(())
}

fn render(a: RenderArgs) -> anyhow::Result<()> {
    let mut plant = a.scene.load()?;
    let hold = plant.hold_command();
    plant.apply_command(&hold);
    for _ in 0..(a.settle / plant.timestep()).round() as u64 {
        plant.step();
    }
    let mut cam = Camera::new(
        &plant,
        CameraConfig {
            view: match a.view {
                View::ThirdPerson => kino_sim_mujoco::CameraView::ThirdPerson,
                View::Head => kino_sim_mujoco::CameraView::Head,
            },
            width: a.width,
            height: a.height,
            ..CameraConfig::default()
        },
    )?;
    let mut buf = vec![0u8; cam.frame_bytes()];
    cam.render_rgb(&mut plant, &mut buf)?;
    camera::save_png(&a.out, a.width, a.height, &buf)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
