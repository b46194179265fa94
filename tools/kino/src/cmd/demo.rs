//! `kino demo` (the project's main job), `kino eval`, `kino bench planner`.
//!
//! The demo starts the whole microkernel under the supervisor — the kinematic plant, `control`, `retarget`,
//! `path_planner`, the `executive` (and the recorder) — runs one instruction, and prints the keyframe sequence as it
//! happens, the per-stage goal errors, the planner latency, the final object error against the paper's 0.3 m
//! criterion and the control loop's statistics.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_schemas::{source, ControlStatus};

use crate::supervisor::{self, LaunchFile, Plan, ProcessSpec, UpOptions};

#[derive(clap::Args)]
pub struct DemoArgs {
    /// The operator's instruction.
    #[arg(long, default_value = "Pick up the box and place it at the target.")]
    pub instruction: String,
    /// builtin (embedded default), or ollama:URL#MODEL / openai:URL#MODEL through the vlm_gateway process.
    #[arg(long, default_value = "builtin")]
    pub planner: String,
    /// box (two hands) or bucket (one hand).
    #[arg(long, default_value = "box")]
    pub object: String,
    /// Placement target x,y (m).
    #[arg(long, value_delimiter = ',', default_values_t = [2.5, 1.0])]
    pub target: Vec<f64>,
    /// Object start x,y (m).
    #[arg(long, value_delimiter = ',', default_values_t = [1.5, 0.0])]
    pub object_at: Vec<f64>,
    /// Object half-extents hx,hy,hz (m); default: the library's source object of the task.
    #[arg(long, value_delimiter = ',')]
    pub object_half: Option<Vec<f64>>,
    /// Robot backend: kinematic (the embedded default), or mujoco (physics, with a learned policy in `control`).
    #[arg(long, default_value = "kinematic")]
    pub sim: String,
    /// MuJoCo: the scene (default: runtime/sim_mujoco/scenes/g1_box_bucket.xml; the object starts where the scene
    /// puts it, --object-at applies to the kinematic plant only).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// MuJoCo: the robot MJCF for the scene (default: $KINO_SHARED/robots/g1_12dof/g1_12dof.xml).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// MuJoCo: the policy `control` runs after its stand-up (default: the released G1 walking policy in
    /// $KINO_SHARED/policies/g1_locomotion/).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// MuJoCo: the policy's contract (default: weights/unitree_g1_walking.json).
    #[arg(long)]
    pub policy_contract: Option<PathBuf>,
    /// Task timeout, s.
    #[arg(long, default_value_t = 180.0)]
    pub timeout_s: f64,
    /// Run directory (default: runs/<timestamp>).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Do not record the run.
    #[arg(long)]
    pub no_record: bool,
    /// Print one JSON summary object.
    #[arg(long)]
    pub json: bool,
}

/// Object geometry of the two tasks: half-extents (m), those of the library's source objects (the box of the
/// motion clip, the bucket the bucket keyframes were authored for); `--object-half` scales the scene.
fn object_half(object: &str) -> Result<[f64; 3]> {
    match object {
        "box" => Ok([0.2355, 0.2295, 0.204]),
        "bucket" => Ok([0.15, 0.15, 0.17]),
        other => bail!("unknown object {other:?} (box, bucket)"),
    }
}

fn proc(name: &str, kind: &str, args: Vec<String>) -> ProcessSpec {
    ProcessSpec {
        name: name.into(),
        kind: kind.into(),
        binary: None,
        args,
        cpus: vec![],
        nice: 0,
        restart: true,
        pass_root: true,
    }
}

pub fn run_demo(a: DemoArgs) -> Result<()> {
    if a.sim != "kinematic" && a.sim != "mujoco" {
        bail!("--sim {:?}: kinematic or mujoco", a.sim);
    }
    if a.target.len() != 2 || a.object_at.len() != 2 {
        bail!("--target and --object-at take x,y");
    }
    let half = match &a.object_half {
        Some(h) if h.len() == 3 && h.iter().all(|v| v.is_finite() && *v > 0.0) => {
            [h[0], h[1], h[2]]
        }
        Some(h) => bail!("--object-half takes three positive numbers, got {h:?}"),
        None => object_half(&a.object)?,
    };
    let root = format!("demo-{}", std::process::id());
    let run_dir = a.run_dir.clone().unwrap_or_else(|| {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from("runs").join(format!("demo-{t}"))
    });
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let summary_path = run_dir.join("summary.json");
    let _ = std::fs::remove_file(&summary_path);
    let ncpu = kino_rt::num_cpus();
    let mut control = proc("control", "control", vec!["--priority".into(), "80".into()]);
    if ncpu > 1 {
        control
            .args
            .extend(["--cpu".into(), (ncpu - 1).to_string()]);
    }
    let sim = if a.sim == "mujoco" {
        let shared = std::env::var_os("KINO_SHARED")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"))
            });
        let checkout = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
        let path = |p: &Option<PathBuf>, default: PathBuf| -> Result<String> {
            let p = p.clone().unwrap_or(default);
            if !p.is_file() {
                bail!("{} does not exist", p.display());
            }
            Ok(p.display().to_string())
        };
        let scene = path(
            &a.scene,
            kino_sim_mujoco::scenes_dir().join("g1_box_bucket.xml"),
        )?;
        let robot = path(&a.robot, shared.join("robots/g1_12dof/g1_12dof.xml"))?;
        let policy = path(
            &a.policy,
            shared.join("policies/g1_locomotion/g1_motion_lstm.onnx"),
        )?;
        let contract = path(
            &a.policy_contract,
            checkout.join("weights/unitree_g1_walking.json"),
        )?;
        control.args.extend([
            "--policy".into(),
            policy,
            "--policy-contract".into(),
            contract,
            "--config".into(),
            kino_sim_mujoco::scenes_dir()
                .join("control_sim.toml")
                .display()
                .to_string(),
        ]);
        proc(
            "sim",
            "sim",
            vec![
                "--backend".into(),
                "mujoco".into(),
                "--scene".into(),
                scene,
                "--robot".into(),
                robot,
                // The third-person image the VLM planner sees with each request.
                "--camera-hz".into(),
                "1".into(),
            ],
        )
    } else {
        proc(
            "sim",
            "sim",
            vec![
                "--object".into(),
                format!("{},{},{},0", a.object_at[0], a.object_at[1], half[2]),
                "--object-half".into(),
                format!("{},{},{}", half[0], half[1], half[2]),
            ],
        )
    };
    let mut processes = vec![
        sim,
        control,
        proc("retarget", "retarget", vec![]),
        proc("path_planner", "path_planner", vec![]),
    ];
    let mut planner = "builtin".to_string();
    if a.planner != "builtin" {
        processes.push(proc(
            "vlm_gateway",
            "vlm_gateway",
            vec!["serve".into(), "--planner".into(), a.planner.clone()],
        ));
        planner = "vlm".into();
    }
    let mut recording = None;
    if !a.no_record && supervisor::bin_dir().join("recorder").is_file() {
        let out = run_dir.join("recording.mcap");
        processes.push(proc(
            "recorder",
            "recorder",
            vec![
                "--out".into(),
                run_dir.display().to_string(),
                "--name".into(),
                "recording.mcap".into(),
            ],
        ));
        recording = Some(out);
    }
    let mut exec = proc(
        "executive",
        "executive",
        vec![
            "--instruction".into(),
            a.instruction.clone(),
            "--task".into(),
            a.object.clone(),
            "--planner".into(),
            planner,
            "--target".into(),
            format!("{},{}", a.target[0], a.target[1]),
            "--timeout-s".into(),
            a.timeout_s.to_string(),
            "--summary-json".into(),
            summary_path.display().to_string(),
        ],
    );
    exec.restart = false;
    processes.push(exec);
    let file = LaunchFile {
        root: root.clone(),
        restart_backoff_ms: 200,
        restart_budget: 5,
        sweep_interval_ms: 500,
        process: processes,
        bus: Default::default(),
    };
    let plan = Plan::validate(file)?;
    if !a.json {
        eprintln!("kino demo: run directory {}", run_dir.display());
        if let Some(r) = &recording {
            eprintln!("kino demo: recording to {}", r.display());
        }
    }
    // Watch the control loop's statistics from a thread of our own while the supervisor runs the set.
    let watch_root = root.clone();
    let (tx, rx) = std::sync::mpsc::channel::<(f64, ControlStatus)>();
    let stop_watch = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sw = stop_watch.clone();
    let t0 = Instant::now();
    let watcher = std::thread::spawn(move || {
        let Ok(bus) = kino_bus::Bus::new(&watch_root, "demo-watch", source::TEST) else {
            return;
        };
        let Ok(mut st) = bus.subscriber::<ControlStatus>() else {
            return;
        };
        while !sw.load(std::sync::atomic::Ordering::Relaxed) {
            if st.poll() {
                if let Some(s) = st.latest() {
                    let _ = tx.send((t0.elapsed().as_secs_f64(), *s));
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let opts = UpOptions {
        seconds: Some(a.timeout_s + 30.0),
        state_file: None,
        log_dir: Some(run_dir.join("logs")),
        inherit_output: if a.json {
            vec![]
        } else {
            vec!["executive".into()]
        },
        exit_with: Some("executive".into()),
    };
    supervisor::run(&plan, &opts)?;
    stop_watch.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = watcher.join();
    let statuses: Vec<(f64, ControlStatus)> = rx.try_iter().collect();
    let last_status = statuses.last().map(|(_, s)| *s);
    let timeline = status_timeline(&statuses);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary_path).with_context(|| {
            format!(
                "the executive wrote no summary ({}); see {}/logs",
                summary_path.display(),
                run_dir.display()
            )
        })?)?;
    let keyframes: Vec<serde_json::Value> = summary["keyframes"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .map(|k| {
            serde_json::json!({
                "name": k["name"], "start_s": k["start_s"], "end_s": k["end_s"], "succeeded": k["succeeded"],
                "root_err_m": k["root_err_m"], "joint_rmse_rad": k["joint_rmse_rad"], "object_err_m": k["object_err_m"],
            })
        })
        .collect();
    let control = last_status.map(|s| {
        serde_json::json!({
            "ticks": s.ticks, "overruns": s.overruns, "skipped_ticks": s.skipped_ticks,
            "wake_us": {"p50": s.wake_p50_us, "p99": s.wake_p99_us, "max": s.wake_max_us},
            "compute_us": {"p50": s.compute_p50_us, "p99": s.compute_p99_us, "max": s.compute_max_us},
            "loop_allocations": s.loop_allocations, "safety_interventions": s.safety_interventions,
            "rt_ok": s.rt_ok != 0,
            "timeline": timeline,
        })
    });
    let out = serde_json::json!({
        "instruction": a.instruction,
        "object": a.object,
        "task_complete": summary["task_complete"],
        "success": summary["success"],
        "object_error_m": summary["object_error_m"],
        "success_radius_m": 0.3,
        "recording": recording.as_ref().map(|p| p.display().to_string()),
        "keyframes": keyframes,
        "planner": {
            "kind": a.planner,
            "requests": summary["planner_requests"],
            "p50_ms": summary["planner_p50_ms"],
            "max_ms": summary["planner_max_ms"],
            "invalid_replies": summary["invalid_replies"],
            "failures": summary["planner_failures"],
            "fallback_used": summary["fallback_used"],
        },
        "control": control,
        "wall_s": t0.elapsed().as_secs_f64(),
        "run_dir": run_dir.display().to_string(),
    });
    if a.json {
        println!("{out}");
    } else {
        println!();
        println!(
            "keyframe                         start    end   ok   root_err  joint_rmse  object_err"
        );
        for k in &keyframes {
            let f =
                |v: &serde_json::Value| v.as_f64().map(|x| format!("{x:.3}")).unwrap_or("-".into());
            println!(
                "{:<30} {:>6} {:>6} {:>4} {:>10} {:>11} {:>11}",
                k["name"].as_str().unwrap_or("?"),
                f(&k["start_s"]),
                f(&k["end_s"]),
                match k["succeeded"].as_bool() {
                    Some(true) => "yes",
                    Some(false) => "NO",
                    None => "-",
                },
                f(&k["root_err_m"]),
                f(&k["joint_rmse_rad"]),
                f(&k["object_err_m"])
            );
        }
        println!();
        println!(
            "task complete: {}   success (object within 0.3 m of the target): {}   object error: {}",
            out["task_complete"],
            out["success"],
            out["object_error_m"].as_f64().map(|d| format!("{d:.3} m")).unwrap_or("-".into())
        );
        println!(
            "planner: {} requests, p50 {:.2} ms, max {:.2} ms, {} invalid replies",
            out["planner"]["requests"],
            out["planner"]["p50_ms"].as_f64().unwrap_or(0.0),
            out["planner"]["max_ms"].as_f64().unwrap_or(0.0),
            out["planner"]["invalid_replies"]
        );
        if let Some(c) = &out["control"].as_object() {
            println!(
                "control loop: {} ticks, {} overruns, wake p50/p99/max {}/{}/{} µs, {} allocations in the loop",
                c["ticks"], c["overruns"], c["wake_us"]["p50"], c["wake_us"]["p99"], c["wake_us"]["max"], c["loop_allocations"]
            );
        }
        if let Some(r) = &recording {
            println!("recording: {}", r.display());
        }
    }
    Ok(())
}

fn reason_name(r: u32) -> &'static str {
    use ipc_schemas::mode_reason as m;
    match r {
        m::STARTUP => "startup",
        m::STATE_STALE => "state_stale",
        m::NON_FINITE => "non_finite",
        m::OPERATOR => "operator",
        m::STAND_UP_DONE => "stand_up_done",
        m::GOAL_RECEIVED => "goal_received",
        m::POLICY_FAULT => "policy_fault",
        m::STATE_RECOVERED => "state_recovered",
        _ => "other",
    }
}

/// The control loop's (goal, mode, reason) as the demo watched it: one entry per change, `[t_s, goal_id, mode,
/// reason]` (t from the
/// demo's start), so that a test can see which goal was held, for how long, and that the loop never fell back to
/// damping after standing up.
fn status_timeline(statuses: &[(f64, ControlStatus)]) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    let mut last: Option<(u64, u32, u32)> = None;
    for (t, s) in statuses {
        if last != Some((s.goal_id, s.mode, s.mode_reason)) {
            last = Some((s.goal_id, s.mode, s.mode_reason));
            let mode = ipc_schemas::ControlMode::from_u32(s.mode)
                .map(|m| format!("{m:?}"))
                .unwrap_or_else(|| format!("unknown({})", s.mode));
            out.push(serde_json::json!([
                t,
                s.goal_id,
                mode,
                reason_name(s.mode_reason)
            ]));
        }
    }
    out
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Number of trials.
    #[arg(long, default_value_t = 10)]
    pub trials: usize,
    /// Random seed of the trial layouts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value = "box")]
    pub object: String,
    #[arg(long)]
    pub json: bool,
    /// Success-rate map: instead of the random trials (--trials, --seed are then unused), run --trials-per-cell
    /// trials at each cell of a --grid × --grid grid of placement targets covering ±2 m around the object, which
    /// starts at (1.5, 0) (cells whose centre is not 0.2–2.0 m from it are not run), and draw the map to this PNG.
    /// The JSON's rates and results are then the grid's, and it gains `map: {png, grid, cells}`.
    #[arg(long)]
    pub map_out: Option<PathBuf>,
    /// Cells per side of the map (--map-out); each trial takes ~17 s on the kinematic plant.
    #[arg(long, default_value_t = 5)]
    pub grid: usize,
    /// Trials per cell of the map (--map-out).
    #[arg(long, default_value_t = 1)]
    pub trials_per_cell: usize,
}

/// A small deterministic generator for trial layouts (splitmix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// `kino demo --json --no-record ARGS --run-dir DIR` as a subprocess of this binary; its summary object.
fn demo_subprocess(args: &[String], run_dir: &std::path::Path) -> Result<serde_json::Value> {
    let out = std::process::Command::new(std::env::current_exe()?)
        .args(["demo", "--json", "--no-record"])
        .args(args)
        .arg("--run-dir")
        .arg(run_dir)
        .output()
        .context("running kino demo")?;
    serde_json::from_slice(&out.stdout).with_context(|| {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: String = err
            .chars()
            .rev()
            .take(2000)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        format!(
            "kino demo printed no summary ({}); stderr: {tail}; logs in {}",
            out.status,
            run_dir.display()
        )
    })
}

/// The outcome of one `kino eval` trial.
pub struct TrialResult {
    pub approach: bool,
    pub pick: bool,
    pub place: bool,
    pub success: bool,
    pub object_error_m: serde_json::Value,
}

/// One trial: `kino demo --json --no-record` as a subprocess with the object at `obj_xy` and the placement target
/// at `target_xy`. A demo that prints no summary counts as failed at every stage.
pub fn run_trial(
    object: &str,
    obj_xy: [f64; 2],
    target_xy: [f64; 2],
    run_dir: &std::path::Path,
) -> Result<TrialResult> {
    let (obj, target) = (obj_xy, target_xy);
    let v = demo_subprocess(
        &[
            "--object".into(),
            object.into(),
            "--object-at".into(),
            format!("{},{}", obj[0], obj[1]),
            "--target".into(),
            format!("{},{}", target[0], target[1]),
        ],
        run_dir,
    )
    .unwrap_or_else(|e| {
        eprintln!("kino eval: trial failed: {e:#}");
        serde_json::Value::Null
    });
    let stage_ok = |tag: &str| {
        v["keyframes"].as_array().map(|ks| {
            ks.iter().any(|k| {
                k["name"].as_str().map(|n| n.contains(tag)).unwrap_or(false)
                    && k["succeeded"] == true
            })
        })
    };
    Ok(TrialResult {
        approach: stage_ok("approach").unwrap_or(false),
        pick: stage_ok("lift").unwrap_or(false) || stage_ok("pick").unwrap_or(false),
        place: v["object_error_m"]
            .as_f64()
            .map(|e| e <= 0.3)
            .unwrap_or(false),
        success: v["success"].as_bool().unwrap_or(false),
        object_error_m: v["object_error_m"].clone(),
    })
}

pub fn run_eval(a: EvalArgs) -> Result<()> {
    if let Some(png) = &a.map_out {
        return super::eval_map::run_map(&a, png);
    }
    let mut rng = Rng(a.seed);
    let mut results = Vec::new();
    let (mut approach, mut pick, mut place, mut e2e) = (0usize, 0usize, 0usize, 0usize);
    for trial in 0..a.trials {
        // The paper's ablation ranges: start distance to the box 0.5–2.3 m, target 0.2–2.0 m from the box.
        let d = rng.range(0.5, 2.3);
        let dir = rng.range(-0.6, 0.6);
        let obj = [d * dir.cos(), d * dir.sin()];
        let td = rng.range(0.2, 2.0);
        let tdir = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let target = [obj[0] + td * tdir.cos(), obj[1] + td * tdir.sin()];
        let run_dir =
            std::env::temp_dir().join(format!("kino-eval-{}-{trial}", std::process::id()));
        let r = run_trial(&a.object, obj, target, &run_dir)?;
        let ok = r.success;
        approach += r.approach as usize;
        pick += r.pick as usize;
        place += r.place as usize;
        e2e += ok as usize;
        results.push(serde_json::json!({"trial": trial, "object": obj, "target": target, "success": ok, "object_error_m": r.object_error_m}));
        if !a.json {
            eprintln!(
                "trial {trial}: object ({:.2}, {:.2}) target ({:.2}, {:.2}) → success {ok}",
                obj[0], obj[1], target[0], target[1]
            );
        }
    }
    let n = a.trials.max(1) as f64;
    let out = serde_json::json!({
        "trials": a.trials,
        "success": {"approach": approach as f64 / n, "pick": pick as f64 / n, "place": place as f64 / n, "end_to_end": e2e as f64 / n},
        "results": results,
        "note": "on the kinematic plant this measures the planning stack, not a policy",
    });
    super::up::print_out(&out, a.json);
    Ok(())
}

#[derive(clap::Args)]
pub struct BenchPlannerArgs {
    /// Requests per protocol.
    #[arg(long, default_value_t = 200)]
    pub requests: usize,
    /// Also run `kino demo` twice through a local protocol-faithful VLM server — once answering at once, once
    /// hanging for `--stall-s` from its `--stall-at`-th request — and compare the control loop's statistics
    /// (`--stall-s 0`: the first run only).
    #[arg(long)]
    pub end_to_end: bool,
    #[arg(long, default_value_t = 30.0)]
    pub stall_s: f64,
    #[arg(long, default_value_t = 3)]
    pub stall_at: usize,
    /// Protocol of the end-to-end server: ollama or openai.
    #[arg(long, default_value = "ollama")]
    pub protocol: String,
    #[arg(long, default_value = "box")]
    pub object: String,
    #[arg(long)]
    pub json: bool,
}

/// Runs `kino demo --json` with a local test server standing in for the VLM; returns the demo's summary and the
/// requests the server saw.
pub fn demo_through_mock(
    policy: kino_vlm_gateway::testserver::Policy,
    protocol: kino_vlm_gateway::testserver::Protocol,
    object: &str,
    tag: &str,
) -> Result<(
    serde_json::Value,
    Vec<kino_vlm_gateway::testserver::ObservedRequest>,
)> {
    use kino_vlm_gateway::testserver::{MockConfig, MockServer};
    let mut cfg = MockConfig::new(protocol, policy);
    // Ollama's `think: false` is part of every request the gateway builds; the OpenAI-compatible servers' switches
    // (`chat_template_kwargs`, `reasoning_effort`) are server-specific extras, off by default.
    cfg.require_thinking_off = protocol == kino_vlm_gateway::testserver::Protocol::Ollama;
    let server = MockServer::start(cfg).context("starting the local VLM test server")?;
    let run_dir = std::env::temp_dir().join(format!("kino-bench-e2e-{tag}-{}", std::process::id()));
    let v = demo_subprocess(
        &[
            "--object".into(),
            object.into(),
            "--planner".into(),
            server.planner_spec("mock-vlm"),
        ],
        &run_dir,
    )
    .with_context(|| format!("kino demo ({tag})"))?;
    Ok((v, server.requests()))
}

/// The longest time one goal stayed the control loop's goal, and how often the loop entered damping after it had
/// stood up — for a stale robot state (this VM's scheduling stalls) and for any other reason — from a demo
/// summary's `control.timeline`.
fn timeline_facts(v: &serde_json::Value) -> (f64, usize, usize) {
    let empty = vec![];
    let tl = v["control"]["timeline"].as_array().unwrap_or(&empty);
    let end = v["wall_s"].as_f64().unwrap_or(0.0);
    let mut changes: Vec<(f64, u64)> = Vec::new();
    let mut stood = false;
    let (mut stale, mut other) = (0, 0);
    for e in tl {
        let (t, g, m, why) = (
            e[0].as_f64().unwrap_or(0.0),
            e[1].as_u64().unwrap_or(0),
            e[2].as_str().unwrap_or(""),
            e[3].as_str().unwrap_or(""),
        );
        if changes.last().map(|c| c.1) != Some(g) {
            changes.push((t, g));
        }
        if m == "HoldPose" || m == "Policy" {
            stood = true;
        } else if m == "Damping" && stood {
            if why == "state_stale" {
                stale += 1;
            } else {
                other += 1;
            }
        }
    }
    let mut longest: f64 = 0.0;
    for (i, (t, g)) in changes.iter().enumerate() {
        let until = changes.get(i + 1).map(|c| c.0).unwrap_or(end);
        if *g != 0 {
            longest = longest.max(until - t);
        }
    }
    (longest, stale, other)
}

fn e2e_summary(
    v: &serde_json::Value,
    requests: &[kino_vlm_gateway::testserver::ObservedRequest],
) -> serde_json::Value {
    let (hold, stale, other) = timeline_facts(v);
    let mut control = v["control"].clone();
    if let Some(c) = control.as_object_mut() {
        c.remove("timeline");
    }
    serde_json::json!({
        "success": v["success"], "task_complete": v["task_complete"], "object_error_m": v["object_error_m"],
        "wall_s": v["wall_s"], "planner": v["planner"], "control": control,
        "longest_goal_hold_s": hold,
        "damping_after_stand_up": {"state_stale": stale, "other": other},
        "server_requests": requests.iter().filter(|r| !r.preload).count(),
        "requests_with_shape_errors": requests.iter().filter(|r| !r.shape_errors.is_empty()).count(),
    })
}

/// The demo through a local VLM server, without and with a hang of `stall_s`, and the ratios of the loop's figures.
fn bench_end_to_end(a: &BenchPlannerArgs) -> Result<serde_json::Value> {
    use kino_vlm_gateway::testserver::{Policy, Protocol};
    let protocol = match a.protocol.as_str() {
        "ollama" => Protocol::Ollama,
        "openai" => Protocol::OpenAi,
        other => bail!("--protocol {other:?}: ollama or openai"),
    };
    let task = match a.object.as_str() {
        "box" => kino_keyframes::library::Task::Box,
        "bucket" => kino_keyframes::library::Task::Bucket,
        other => bail!("--object {other:?}: box or bucket"),
    };
    let lib = kino_keyframes::library::Library::embedded_g1();
    // The server's "model" answers the task's stages in order, moving on when the context reports success.
    let steps = kino_executive::BuiltinPlanner::new(&lib, task)?
        .steps()
        .to_vec();
    let (base, base_req) =
        demo_through_mock(Policy::sequence(steps.clone()), protocol, &a.object, "base")?;
    if a.stall_s <= 0.0 {
        return Ok(serde_json::json!({
            "protocol": a.protocol, "object": a.object, "stall_s": 0.0,
            "without_stall": e2e_summary(&base, &base_req),
        }));
    }
    let stalling = Policy::stalling(
        Policy::sequence(steps),
        a.stall_at,
        Duration::from_secs_f64(a.stall_s),
    );
    let (stall, stall_req) = demo_through_mock(stalling, protocol, &a.object, "stall")?;
    let ratio = |path: &[&str]| {
        let get = |v: &serde_json::Value| path.iter().fold(v, |v, k| &v[*k]).as_f64();
        match (get(&stall["control"]), get(&base["control"])) {
            (Some(x), Some(y)) if y > 0.0 => serde_json::json!(x / y),
            _ => serde_json::Value::Null,
        }
    };
    let per_tick = |v: &serde_json::Value, k: &str| {
        let t = v["control"]["ticks"].as_f64().unwrap_or(0.0).max(1.0);
        v["control"][k].as_f64().unwrap_or(0.0) / t
    };
    Ok(serde_json::json!({
        "protocol": a.protocol, "object": a.object, "stall_s": a.stall_s, "stall_at_request": a.stall_at,
        "without_stall": e2e_summary(&base, &base_req),
        "with_stall": e2e_summary(&stall, &stall_req),
        "ratio_with_to_without": {
            "wake_p50": ratio(&["wake_us", "p50"]), "wake_p99": ratio(&["wake_us", "p99"]),
            "compute_p50": ratio(&["compute_us", "p50"]), "compute_p99": ratio(&["compute_us", "p99"]),
            "overruns_per_tick": {"without": per_tick(&base, "overruns"), "with": per_tick(&stall, "overruns")},
        },
    }))
}

/// Gateway overhead per request (request build, image encoding, HTTP to a local protocol-faithful server, strict
/// validation; the model's own time is zero there) for both protocols, and the executive's decision latency with
/// the built-in planner on a recorded context.
pub fn bench_planner(a: BenchPlannerArgs) -> Result<()> {
    use kino_vlm_gateway::bench::{bench_overhead, BenchConfig};
    use kino_vlm_gateway::testserver::Protocol;
    let mut out = serde_json::Map::new();
    for (name, protocol) in [("ollama", Protocol::Ollama), ("openai", Protocol::OpenAi)] {
        let cfg = BenchConfig {
            requests: a.requests,
            protocol,
            ..Default::default()
        };
        let r = bench_overhead(&cfg).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        out.insert(format!("gateway_{name}"), serde_json::to_value(&r)?);
    }
    // Executive decision latency: the built-in planner's choice on the embedded library.
    let lib = kino_keyframes::library::Library::embedded_g1();
    let mut p = kino_executive::BuiltinPlanner::new(&lib, kino_keyframes::library::Task::Box)?;
    let ctx = kino_executive::PlannerContext {
        previous_succeeded: true,
        ..Default::default()
    };
    let mut t = Vec::with_capacity(10_000);
    use kino_executive::Planner;
    for _ in 0..10_000 {
        let t0 = Instant::now();
        let c = p.next("pick up the box", &ctx)?;
        t.push(t0.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(c);
        p.reset();
    }
    t.sort_by(|x, y| x.partial_cmp(y).unwrap());
    out.insert(
        "executive_decision_us".into(),
        serde_json::json!({"p50": t[t.len() / 2], "p99": t[t.len() * 99 / 100], "max": t[t.len() - 1]}),
    );
    if a.end_to_end {
        out.insert("end_to_end".into(), bench_end_to_end(&a)?);
    }
    let v = serde_json::Value::Object(out);
    super::up::print_out(&v, a.json);
    Ok(())
}
