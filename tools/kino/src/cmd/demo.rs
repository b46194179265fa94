//! `kino demo` (the project's main job): the whole microkernel under the supervisor runs one instruction
//! (`kino_launch::demo`); prints the keyframe sequence, the per-stage goal errors, the planner latency, the final
//! object error against the paper's 0.3 m criterion and the control loop's statistics.

use std::path::PathBuf;

use anyhow::{bail, Result};
use kino_launch::demo::run_demo;
use kino_launch::recording::default_run_dir;
use kino_launch::report::DemoReport;
use kino_launch::scenario::{Backend, MujocoFiles, MujocoRobot, Object, Scenario};

#[derive(clap::Args)]
pub struct Args {
    /// The operator's instruction.
    #[arg(long, default_value = "Pick up the box and place it at the target.")]
    pub instruction: String,
    /// builtin (embedded default), or ollama:URL#MODEL / openai:URL#MODEL through the vlm_gateway process.
    #[arg(long, default_value = "builtin")]
    pub planner: String,
    #[arg(long, value_enum, default_value_t = Object::Box)]
    pub object: Object,
    /// Placement target x,y (m).
    #[arg(long, value_delimiter = ',', default_values_t = [2.5, 1.0])]
    pub target: Vec<f64>,
    /// Object start x,y (m).
    #[arg(long, value_delimiter = ',', default_values_t = [1.5, 0.0])]
    pub object_at: Vec<f64>,
    /// Object half-extents hx,hy,hz (m); default: the library's source object of the task.
    #[arg(long, value_delimiter = ',')]
    pub object_half: Option<Vec<f64>>,
    /// Robot backend: mujoco (physics: the object moves only by contact forces), or kinematic (the fast plant for
    /// planner logic: it follows goals exactly and carries an object by rule, not physics).
    #[arg(long, value_enum, default_value_t = Backend::Mujoco)]
    pub sim: Backend,
    /// MuJoCo: the robot and what drives it: g1-wbc (29 DoF, holosoma walking policy + whole-body keyframe
    /// controller: the task), or g1-walk12 (12 DoF, the released Unitree walking policy: walks only).
    #[arg(long, value_enum, default_value_t = MujocoRobot::G1Wbc)]
    pub mujoco_robot: MujocoRobot,
    /// MuJoCo: run in real time instead of lockstep (lockstep, the default, steps physics only when control has
    /// answered, so a loaded machine slows the run down instead of changing it).
    #[arg(long)]
    pub real_time: bool,
    /// MuJoCo: the scene (default: runtime/sim_mujoco/scenes/g1_box_bucket.xml).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// MuJoCo: the robot MJCF for the scene (default: that of --mujoco-robot, in $KINO_SHARED/robots/).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// MuJoCo: the policy `control` runs after its stand-up (default: that of --mujoco-robot).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// MuJoCo: the policy's contract (default: that of --mujoco-robot, in weights/).
    #[arg(long)]
    pub policy_contract: Option<PathBuf>,
    /// Task timeout, wall-clock s (default: 900 for MuJoCo in lockstep, 180 otherwise).
    #[arg(long)]
    pub timeout_s: Option<f64>,
    /// Run directory (default: runs/<timestamp>).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Do not record the run.
    #[arg(long)]
    pub no_record: bool,
    /// Serve the live Foxglove view (WebSocket) on ADDR:PORT, default 127.0.0.1:8765 (another address exposes the
    /// robot's data to that network). Layout: services/foxglove_bridge/layout/kino.json.
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = kino_launch::foxglove::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    /// MuJoCo: the object's pose from the head camera's AprilTags (the `perception` process) instead of the
    /// simulator's ground truth, which is then recorded for evaluation only.
    #[arg(long)]
    pub perception: bool,
}

fn scenario(a: Args) -> Result<Scenario> {
    if a.target.len() != 2 || a.object_at.len() != 2 {
        bail!("--target and --object-at take x,y");
    }
    let object_half = match &a.object_half {
        Some(h) if h.len() == 3 && h.iter().all(|v| v.is_finite() && *v > 0.0) => {
            [h[0], h[1], h[2]]
        }
        Some(h) => bail!("--object-half takes three positive numbers, got {h:?}"),
        None => a.object.half_extents(),
    };
    let mujoco = match a.sim {
        Backend::Kinematic if a.perception => {
            bail!("--perception needs the MuJoCo backend (the kinematic plant renders no camera)")
        }
        Backend::Kinematic => None,
        Backend::Mujoco => Some(MujocoFiles::resolve(
            a.mujoco_robot,
            a.scene,
            a.robot,
            a.policy,
            a.policy_contract,
        )?),
    };
    Ok(Scenario {
        root: format!("demo-{}", std::process::id()),
        instruction: a.instruction,
        object: a.object,
        planner: a.planner,
        target: [a.target[0], a.target[1]],
        object_at: [a.object_at[0], a.object_at[1]],
        object_half,
        lockstep: mujoco.is_some() && !a.real_time,
        timeout_s: a.timeout_s.unwrap_or(if mujoco.is_some() && !a.real_time {
            900.0
        } else {
            180.0
        }),
        mujoco,
        run_dir: a.run_dir.unwrap_or_else(|| default_run_dir("demo")),
        record: !a.no_record && kino_launch::bin_dir().join("recorder").is_file(),
        foxglove: a.foxglove,
        ncpu: kino_rt::num_cpus(),
        restart_budget: 5,
        perception: a.perception,
    })
}

pub fn run(a: Args, json: bool) -> Result<()> {
    let sc = scenario(a)?;
    if !json {
        eprintln!("kino demo: run directory {}", sc.run_dir.display());
        if let Some(r) = sc.recording_path() {
            eprintln!("kino demo: recording to {}", r.display());
        }
        if let Some(f) = &sc.foxglove {
            eprintln!("kino demo: Foxglove live view on ws://{f}");
        }
    }
    let out = run_demo(&sc, !json)?;
    if json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        print_table(&out);
    }
    Ok(())
}

fn print_table(out: &DemoReport) {
    let f = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or("-".into());
    println!();
    println!(
        "keyframe                         start    end   ok   root_err  joint_rmse  object_err"
    );
    for k in &out.keyframes {
        let ok = match k.succeeded {
            Some(true) => "yes",
            Some(false) => "NO",
            None => "-",
        };
        println!(
            "{:<30} {:>6} {:>6} {:>4} {:>10} {:>11} {:>11}",
            k.name,
            f(Some(k.start_s)),
            f(k.end_s),
            ok,
            f(k.root_err_m),
            f(k.joint_rmse_rad),
            f(k.object_err_m)
        );
    }
    println!();
    println!(
        "task complete: {}   success (object within 0.3 m of the target): {}   object error: {}",
        out.task_complete,
        out.success,
        out.object_error_m
            .map(|d| format!("{d:.3} m"))
            .unwrap_or("-".into())
    );
    if let Some(d) = out.backend_object_error_m {
        println!(
            "object in the backend's physics: {d:.3} m from the target, tilted {}   the runtime's object state: {}",
            out.backend_object_tilt_deg
                .map(|t| format!("{t:.1}°"))
                .unwrap_or("-".into()),
            out.object_source
        );
    }
    let p = &out.planner;
    println!(
        "planner: {} requests, p50 {:.2} ms, max {:.2} ms, {} invalid replies",
        p.requests, p.p50_ms, p.max_ms, p.invalid_replies
    );
    if let Some(c) = &out.control {
        println!(
            "control loop: {} ticks, {} overruns, wake p50/p99/max {}/{}/{} µs, {} allocations in the loop",
            c.ticks, c.overruns, c.wake_us.p50, c.wake_us.p99, c.wake_us.max, c.loop_allocations
        );
    }
    println!(
        "backend: {}{}",
        out.backend,
        out.robot
            .as_deref()
            .map(|r| format!(" ({r})"))
            .unwrap_or_default()
    );
    if let (Some(fell), Some(p)) = (out.fell, out.pelvis_min_m) {
        println!(
            "fell: {}   lowest pelvis: {p:.3} m   object lifted up to: {}",
            if fell { "YES" } else { "no" },
            out.object_lift_max_m
                .map(|z| format!("{z:.3} m"))
                .unwrap_or("-".into())
        );
    }
    if let Some(r) = &out.recording {
        println!("recording: {r}");
    }
    if let Some(v) = &out.video {
        println!("video: {v}");
    }
}
