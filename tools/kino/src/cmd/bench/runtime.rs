//! `kino bench policy | sim | wbc`: the runtime components' own figures.

use std::path::PathBuf;

use anyhow::Result;
use kino_benchmarks::{policy as policybench, sim as simbench, wbc as wbcbench};
use kino_launch::scenario::checkout_dir;
use kino_rt::shared_dir;
use kino_sim_mujoco::{RobotConfig, SceneSpec};

use crate::output::print;

#[derive(clap::Args)]
pub struct PolicyArgs {
    #[arg(long, default_value_t = 5000)]
    pub iters: usize,
    #[arg(long, default_value_t = 500)]
    pub warmup: usize,
    /// CPU to pin to.
    #[arg(long, default_value_t = 1)]
    pub cpu: usize,
    /// Walking policy ONNX (default: <shared>/policies/g1_locomotion/g1_motion_lstm.onnx).
    #[arg(long)]
    pub walking: Option<PathBuf>,
    /// Where generated test policies are cached (default <workspace>/.cache/kino_policy).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct SimArgs {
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
}

#[derive(clap::Args)]
pub struct WbcArgs {
    /// CPU to pin the timed thread to.
    #[arg(long, default_value_t = 1)]
    cpu: usize,
    /// The 29-DoF G1 MJCF (default: <shared>/robots/g1/g1_mjlab_nomesh.xml).
    #[arg(long)]
    robot: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct PerceptionArgs {
    /// Times the rendered views are run through the detector for the rate.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Instead of rendered views: run the pipeline offline on a recorded run's head-camera images and robot states,
    /// against the object state recorded beside them (the simulator's truth in a run without perception).
    #[arg(long)]
    recording: Option<std::path::PathBuf>,
    /// The recording's image channel.
    #[arg(long, default_value = "/camera/head/image")]
    images: String,
}

pub fn perception(a: PerceptionArgs, json: bool) -> Result<()> {
    if let Some(rec) = &a.recording {
        let r = kino_benchmarks::perception::on_recording(rec, &a.images)?;
        if json {
            return print(&r, true);
        }
        println!(
            "{}: {} samples, object reported in {} ({} held by the hands), {} compared with the truth",
            r.mode, r.samples, r.reported, r.held, r.compared
        );
        println!(
            "not held: p50/p99/max {:.1}/{:.1}/{:.1} mm, rotation p99 {:.2}°; held: {:.1}/{:.1}/{:.1} mm, rotation p99 {:.1}°; age p50/p99 {:.0}/{:.0} ms",
            r.pos_err_mm.p50,
            r.pos_err_mm.p99,
            r.pos_err_mm.max,
            r.rot_err_deg.p99,
            r.held_pos_err_mm.p50,
            r.held_pos_err_mm.p99,
            r.held_pos_err_mm.max,
            r.held_rot_err_deg.p99,
            r.age_ms.p50,
            r.age_ms.p99
        );
        return Ok(());
    }
    let r = kino_benchmarks::perception::bench_perception(a.rounds)?;
    if json {
        return print(&r, true);
    }
    println!(
        "{:>6} {:>6} {:>5} {:>9} {:>9}",
        "dist_m", "yaw", "tags", "pos_mm", "yaw_deg"
    );
    for v in &r.per_view {
        println!(
            "{:>6.1} {:>6.0} {:>5} {:>9.1} {:>9.2}",
            v.distance_m, v.box_yaw_deg, v.tags_seen, v.pos_err_mm, v.yaw_err_deg
        );
    }
    println!(
        "1–2 m: position error p50 {:.1} mm, p99 {:.1} mm; yaw p50 {:.2}°, p99 {:.2}° (all views: p99 {:.1} mm, {:.2}°); \
         {} of {} views without an accepted tag; {:.1} frames/s on one core",
        r.pos_err_mm.p50,
        r.pos_err_mm.p99,
        r.yaw_err_deg.p50,
        r.yaw_err_deg.p99,
        r.pos_err_mm_all.p99,
        r.yaw_err_deg_all.p99,
        r.views_without_a_tag,
        r.views,
        r.fps
    );
    Ok(())
}

pub fn wbc(a: WbcArgs, json: bool) -> Result<()> {
    let cfg = wbcbench::WbcBenchConfig {
        robot: a
            .robot
            .unwrap_or_else(|| shared_dir().join("robots/g1/g1_mjlab_nomesh.xml")),
        cpu: Some(a.cpu),
    };
    print(&wbcbench::run(&cfg)?, json)
}

pub fn policy(a: PolicyArgs, json: bool) -> Result<()> {
    let cfg = policybench::BenchConfig {
        walking_contract: checkout_dir().join("weights/unitree_g1_walking.json"),
        walking_onnx: a
            .walking
            .unwrap_or_else(|| shared_dir().join("policies/g1_locomotion/g1_motion_lstm.onnx")),
        cache_dir: a
            .cache_dir
            .unwrap_or_else(kino_policy_reference::testpolicy::cache_dir),
        iters: a.iters,
        warmup: a.warmup,
        cpu: Some(a.cpu),
    };
    print(&policybench::run(&cfg)?, json)
}

pub fn sim(a: SimArgs, json: bool) -> Result<()> {
    let shared = a.shared.unwrap_or_else(shared_dir);
    let case = |name: &str, scene, robot| simbench::BenchCase {
        name: name.into(),
        scene,
        robot,
    };
    let cfg = simbench::BenchConfig {
        cases: vec![
            case(
                "g1_12dof",
                SceneSpec::file(shared.join("robots/g1_12dof/scene.xml")),
                RobotConfig::default(),
            ),
            case(
                "g1_29dof",
                SceneSpec::with_robot(
                    kino_sim_mujoco::scenes_dir().join("g1_flat.xml"),
                    shared.join("robots/g1/g1_mjlab_nomesh.xml"),
                ),
                RobotConfig::default().with_stiff_waist(),
            ),
        ],
        policy: a
            .policy
            .unwrap_or_else(|| shared.join("policies/g1_locomotion/g1_motion_lstm.onnx")),
        meta: a
            .meta
            .unwrap_or_else(|| checkout_dir().join("weights/unitree_g1_walking.json")),
        seconds: a.seconds,
    };
    let r = simbench::run(&cfg)?;
    if json {
        return print(&r, true);
    }
    for c in &r.results {
        println!(
            "{:10} {:>9.0} steps/s with policy ({:.1}× real time wall clock, {:.1}× per CPU second), {:>9.0} steps/s physics only{}",
            c.name, c.steps_per_s, c.realtime_factor, c.realtime_factor_cpu, c.physics_only_steps_per_s,
            if c.fell { "  (FELL)" } else { "" }
        );
    }
    Ok(())
}
