//! `kino sim walk`, `kino sim render`, `kino bench sim`: MuJoCo sim-to-sim. Thin: the logic is in
//! kino_sim_mujoco (walk, camera, bench).
use anyhow::{bail, Context};
use kino_policy::{LoadOptions, Policy};
use kino_sim_mujoco::walk::{run_schedule, Segment, Walker};
use kino_sim_mujoco::{
    bench as simbench, camera, Armature, Camera, CameraConfig, Mode, MujocoPlant, PlantOptions,
    RobotConfig, SceneSpec,
};
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum SimCmd {
    /// Walk a velocity-commanded policy in MuJoCo and report whether it fell and how far it went.
    Walk(WalkArgs),
    /// Render the third-person camera image of a scene to a PNG.
    Render(RenderArgs),
    /// The `sim` process (MuJoCo backend) driven by the `control` process over the bus, the policy walking to a
    /// goal pose; optionally with the fault helpers running beside it.
    BusWalk(BusWalkArgs),
}

#[derive(clap::Args, Debug)]
pub struct BusWalkArgs {
    /// Scene MJCF (a complete model, or a project scene with --robot).
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    robot: Option<PathBuf>,
    #[arg(long)]
    robot_config: Option<PathBuf>,
    /// Policy ONNX file.
    #[arg(long)]
    policy: PathBuf,
    /// Policy contract JSON (e.g. weights/unitree_g1_walking.json).
    #[arg(long)]
    meta: PathBuf,
    /// Goal root pose x,y,yaw (m, m, rad; world frame).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    goal: Vec<f64>,
    /// Simulated seconds (stand-up included).
    #[arg(long)]
    seconds: f64,
    /// sim and control in lockstep (deterministic, as fast as the CPU allows); default: both in real time.
    #[arg(long)]
    lockstep: bool,
    /// Control configuration (default: runtime/sim_mujoco/scenes/control_sim.toml, a short stand-up for a robot
    /// that starts on its feet).
    #[arg(long)]
    control_config: Option<PathBuf>,
    /// Held-joint gains for control (`control --held-gains`), e.g. `waist=/15` for the 29-DoF MJCF.
    #[arg(long)]
    held_gains: Option<String>,
    /// Run the fault helpers (flood, CPU hog, a bus client killed every 200 ms) during the walk.
    #[arg(long)]
    faults: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Scene, robot and robot configuration.
#[derive(clap::Args, Debug, Clone)]
pub struct SceneArgs {
    /// Scene MJCF: a complete model, or a project scene (runtime/sim_mujoco/scenes/) together with --robot.
    #[arg(long)]
    model: PathBuf,
    /// Robot MJCF to put into a project scene's `robot` model slot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Robot configuration TOML (armature, hold gains), e.g. runtime/sim_mujoco/scenes/g1_29dof.toml.
    #[arg(long)]
    robot_config: Option<PathBuf>,
    /// Armature source, overriding the configuration: `model` or `joint_table`.
    #[arg(long)]
    armature: Option<String>,
    /// Hold-gain overrides for joints the policy does not drive: PATTERN=KP/KD[,…] (`waist=/15`).
    #[arg(long)]
    hold_gains: Option<String>,
    /// Physics step, s (default: the model's).
    #[arg(long)]
    dt: Option<f64>,
}

impl SceneArgs {
    fn load(&self) -> anyhow::Result<MujocoPlant> {
        let mut cfg = match &self.robot_config {
            Some(p) => RobotConfig::from_file(p)?,
            None => RobotConfig::default(),
        };
        match self.armature.as_deref() {
            None => {}
            Some("model") => cfg.armature = Armature::Model,
            Some("joint_table") => cfg.armature = Armature::JointTable,
            Some(o) => bail!("--armature {o}: expected `model` or `joint_table`"),
        }
        if let Some(h) = &self.hold_gains {
            cfg.apply_hold_spec(h)?;
        }
        let scene = SceneSpec {
            scene: self.model.clone(),
            robot: self.robot.clone(),
        };
        let opts = PlantOptions {
            timestep: self.dt,
            ..PlantOptions::default()
        };
        MujocoPlant::load(&scene, cfg, opts)
            .with_context(|| format!("loading {}", self.model.display()))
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
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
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
}

pub fn run(c: SimCmd) -> anyhow::Result<()> {
    match c {
        SimCmd::Walk(a) => walk(a),
        SimCmd::Render(a) => render(a),
        SimCmd::BusWalk(a) => bus_walk(a),
    }
}

fn tilt_of(q: &[f32; 4]) -> f64 {
    kino_sim_mujoco::plant::quat_tilt(&q.map(f64::from))
}

fn bus_walk(a: BusWalkArgs) -> anyhow::Result<()> {
    use super::up::{bin, read_json, run_fault_helpers, spawn_quiet, unique_root};
    use ipc_schemas::{ControlMode, ControlStatus, Goal, RobotState};
    use std::process::Command;
    use std::time::{Duration, Instant};
    let [gx, gy, gyaw]: [f64; 3] = a
        .goal
        .as_slice()
        .try_into()
        .context("--goal takes x,y,yaw")?;
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        bail!("--seconds must be positive");
    }
    let root = unique_root("buswalk");
    let dir = std::env::temp_dir().join(format!("kino-{root}"));
    std::fs::create_dir_all(&dir)?;
    let (sim_json, ctl_json) = (dir.join("sim.json"), dir.join("control.json"));
    let bus = kino_bus::Bus::new(&root, "bus-walk", ipc_schemas::source::TEST)?;
    let mut goal_pub = bus.publisher::<Goal>()?;
    let mut state_sub = bus.subscriber::<RobotState>()?;
    let mut status_sub = bus.subscriber::<ControlStatus>()?;

    let mut sim_cmd = Command::new(bin("sim")?);
    sim_cmd
        .args(["--root", &root, "--backend", "mujoco", "--scene"])
        .arg(&a.model)
        .arg("--report-json")
        .arg(&sim_json);
    if let Some(r) = &a.robot {
        sim_cmd.arg("--robot").arg(r);
    }
    if let Some(r) = &a.robot_config {
        sim_cmd.arg("--robot-config").arg(r);
    }
    if a.lockstep {
        sim_cmd.arg("--lockstep");
    }
    let mut sim = spawn_quiet(&mut sim_cmd)?;
    let stop_all = |children: &mut [&mut std::process::Child]| {
        for c in children.iter_mut() {
            // SAFETY: kill has no memory-safety preconditions; the pid is our live child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        for c in children.iter_mut() {
            let _ = c.wait();
        }
    };
    // The robot as the backend first reports it (held by the scene's hold gains until commands arrive).
    let t_wait = Instant::now();
    let first = loop {
        if state_sub.poll() {
            if let Some(s) = state_sub.latest() {
                break *s;
            }
        }
        if t_wait.elapsed() > Duration::from_secs(20) {
            stop_all(&mut [&mut sim]);
            bail!("the MuJoCo backend published no robot state within 20 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let dt = 0.002;
    let (x0, y0, yaw0) = (
        f64::from(first.root_pos[0]),
        f64::from(first.root_pos[1]),
        kino_sim::plant::quat_yaw(&first.root_quat),
    );
    let goal = Goal {
        goal_id: 1,
        root_pos: [gx as f32, gy as f32, first.root_pos[2]],
        root_quat: kino_sim::plant::yaw_quat(gyaw),
        q: first.q,
        ..Default::default()
    };
    goal_pub.publish(&goal)?;

    let ncpu = kino_rt::num_cpus();
    let mut ctl_cmd = Command::new(bin("control")?);
    ctl_cmd
        .args(["--root", &root, "--policy"])
        .arg(&a.policy)
        .arg("--policy-contract")
        .arg(&a.meta)
        .arg("--report-json")
        .arg(&ctl_json)
        .arg("--config")
        .arg(
            a.control_config
                .clone()
                .unwrap_or_else(|| kino_sim_mujoco::scenes_dir().join("control_sim.toml")),
        )
        .args(["--cpu", &ncpu.saturating_sub(1).to_string()]);
    if let Some(h) = &a.held_gains {
        ctl_cmd.args(["--held-gains", h]);
    }
    if a.lockstep {
        // A lockstep loop waits for each state by polling: no FIFO priority, which would starve the backend.
        ctl_cmd.args(["--lockstep", "--priority", "0"]);
    }
    let mut ctl = spawn_quiet(&mut ctl_cmd)?;

    let kino = std::env::current_exe()?;
    let wall_limit = Duration::from_secs_f64(a.seconds * 4.0 + 60.0);
    let faults = a.faults.then(|| {
        let (kino, root, secs) = (kino.clone(), root.clone(), a.seconds + 5.0);
        std::thread::spawn(move || run_fault_helpers(&kino, &root, secs))
    });
    let t0 = Instant::now();
    let (mut min_z, mut max_tilt, mut fall_s) = (f64::INFINITY, 0.0f64, None::<f64>);
    let mut last = first;
    let mut policy_at_s = None;
    let mut samples = 0u64;
    let timed_out = loop {
        if status_sub.poll() {
            if let Some(st) = status_sub.latest() {
                if policy_at_s.is_none() && st.mode == ControlMode::Policy as u32 {
                    policy_at_s = Some(last.tick as f64 * dt);
                }
            }
        }
        if state_sub.poll() {
            if let Some(s) = state_sub.latest() {
                last = *s;
                samples += 1;
                let z = f64::from(s.root_pos[2]);
                let tilt = tilt_of(&s.root_quat);
                min_z = min_z.min(z);
                max_tilt = max_tilt.max(tilt);
                if fall_s.is_none() && (z < 0.5 || tilt > 60f64.to_radians()) {
                    fall_s = Some(s.tick as f64 * dt);
                }
            }
        }
        if last.tick as f64 * dt >= a.seconds {
            break false;
        }
        if t0.elapsed() > wall_limit {
            break true;
        }
        std::thread::sleep(Duration::from_micros(500));
    };
    let wall_s = t0.elapsed().as_secs_f64();
    stop_all(&mut [&mut ctl, &mut sim]);
    let kills = match faults {
        Some(h) => h
            .join()
            .map_err(|_| anyhow::anyhow!("the fault-helper thread panicked"))??,
        None => 0,
    };
    if timed_out {
        bail!(
            "the walk did not reach {} simulated seconds within {:.0} s of wall time (at {:.1} s)",
            a.seconds,
            wall_limit.as_secs_f64(),
            last.tick as f64 * dt
        );
    }
    let (x1, y1) = (f64::from(last.root_pos[0]), f64::from(last.root_pos[1]));
    let mut dyaw = kino_sim::plant::quat_yaw(&last.root_quat) - yaw0;
    dyaw -= (dyaw / std::f64::consts::TAU).round() * std::f64::consts::TAU;
    let ctl_report = read_json(&ctl_json).unwrap_or(serde_json::Value::Null);
    let sim_report = read_json(&sim_json).unwrap_or(serde_json::Value::Null);
    let out = serde_json::json!({
        "fell": fall_s.is_some(),
        "fall_time_s": fall_s,
        "min_pelvis_z_m": min_z,
        "max_tilt_deg": max_tilt.to_degrees(),
        "start": [x0, y0, yaw0],
        "final_pose": [x1, y1, kino_sim::plant::quat_yaw(&last.root_quat)],
        "displacement_m": [x1 - x0, y1 - y0],
        "yaw_change_rad": dyaw,
        "distance_to_goal_m": ((gx - x1).powi(2) + (gy - y1).powi(2)).sqrt(),
        "policy_entered_at_s": policy_at_s,
        "sim_seconds": last.tick as f64 * dt,
        "wall_seconds": wall_s,
        "state_samples_seen": samples,
        "lockstep": a.lockstep,
        "fault_helper_kills": kills,
        "control": ctl_report.get("loop").cloned().unwrap_or(ctl_report),
        "sim": sim_report,
    });
    super::up::print_out(&out, a.json);
    Ok(())
}

fn walk(a: WalkArgs) -> anyhow::Result<()> {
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
    if a.json {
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

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Simulated seconds per robot.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Reference data folder with robots/ and policies/ (default: $KINO_SHARED, else ../shared of the checkout).
    #[arg(long)]
    shared: Option<PathBuf>,
    /// Policy ONNX (default: <shared>/policies/g1_locomotion/g1_motion_lstm.onnx).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Policy contract (default: weights/unitree_g1_walking.json of the checkout).
    #[arg(long)]
    meta: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let shared = a
        .shared
        .or_else(|| std::env::var_os("KINO_SHARED").map(PathBuf::from))
        .unwrap_or_else(|| root.join("../shared"));
    let cfg = simbench::BenchConfig {
        cases: vec![
            simbench::BenchCase {
                name: "g1_12dof".into(),
                scene: SceneSpec::file(shared.join("robots/g1_12dof/scene.xml")),
                robot: RobotConfig::default(),
            },
            simbench::BenchCase {
                name: "g1_29dof".into(),
                scene: SceneSpec::with_robot(
                    kino_sim_mujoco::scenes_dir().join("g1_flat.xml"),
                    shared.join("robots/g1/g1_mjlab_nomesh.xml"),
                ),
                robot: RobotConfig::default().with_stiff_waist(),
            },
        ],
        policy: a
            .policy
            .unwrap_or_else(|| shared.join("policies/g1_locomotion/g1_motion_lstm.onnx")),
        meta: a
            .meta
            .unwrap_or_else(|| root.join("weights/unitree_g1_walking.json")),
        seconds: a.seconds,
    };
    let r = simbench::run(&cfg)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        for c in &r.results {
            println!(
                "{:10} {:>9.0} steps/s with policy ({:.1}× real time wall clock, {:.1}× per CPU second), {:>9.0} steps/s physics only{}",
                c.name,
                c.steps_per_s,
                c.realtime_factor,
                c.realtime_factor_cpu,
                c.physics_only_steps_per_s,
                if c.fell { "  (FELL)" } else { "" }
            );
        }
    }
    Ok(())
}
