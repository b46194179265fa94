//! `kino bench wbc`: compute per tick of the whole-body keyframe controller on one core, while it really picks up,
//! lifts, puts down and lets go of the task's box in MuJoCo (in process, lockstep), with the allocations counted
//! on the timed thread. The physics step of the same run is timed beside it as the reference: what one 2 ms
//! tick of the simulated robot itself costs on this machine.

use std::path::PathBuf;
use std::time::Instant;

use glam::DVec3;
use ipc_schemas::JointCommand;
use kino_robot::Model;
use kino_sim_mujoco::{scenes_dir, Layout, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
use kino_wbc::controller::{WbcGoal, WbcObject};
use kino_wbc::{KeyframeController, WbcConfig, WbcInput};
use serde::Serialize;

use crate::stats::Spread;

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct WbcBenchConfig {
    /// The 29-DoF G1 MJCF (shared/robots/g1/g1_mjlab_nomesh.xml).
    pub robot: PathBuf,
    /// CPU to pin the timed thread to.
    pub cpu: Option<usize>,
}

#[derive(Debug, Clone, Serialize)]
pub struct WbcBenchReport {
    pub ticks: usize,
    /// Controller compute per tick, µs.
    pub compute_us: Spread,
    /// MuJoCo step of the same run, µs (the reference).
    pub physics_step_us: Spread,
    /// Compute p99 over the 2 ms loop period.
    pub p99_fraction_of_period: f64,
    /// Allocations made by the timed thread inside the controller's ticks (needs the counting allocator).
    pub allocations: u64,
    pub counting_allocator: bool,
    /// What the run did (measured from MuJoCo's state): the box's highest lift, m, and the lowest pelvis, m.
    pub box_lift_max_m: f64,
    pub pelvis_min_m: f64,
    pub pinned_cpu: Option<usize>,
    /// What the real-time settings report (the affinity asked for, granted or not).
    pub affinity: String,
}

/// Whether the process's global allocator counts (the `kino` binary installs `kino_rt::CountingAlloc`).
fn counting_installed() -> bool {
    kino_rt::alloc::arm();
    let a = kino_rt::alloc::armed_allocations();
    drop(std::hint::black_box(Box::new(1u8)));
    let counted = kino_rt::alloc::armed_allocations() > a;
    kino_rt::alloc::disarm();
    counted
}

const BOX_HALF: [f64; 3] = [0.2355, 0.2295, 0.204];

/// Runs the pick–lift–place–release–stand sequence once and times every controller tick.
pub fn run(cfg: &WbcBenchConfig) -> anyhow::Result<WbcBenchReport> {
    let rt = kino_rt::apply(&kino_rt::RtConfig {
        cpu: cfg.cpu,
        fifo_priority: None,
        mlockall: false,
        prefault_stack_bytes: 0,
    });
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), &cfg.robot);
    let mut p = MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default())?;
    let box_at = [0.52, 0.0, BOX_HALF[2]];
    p.place(&Layout {
        robot_pos: [0.0, 0.0, 0.76],
        robot_yaw: 0.0,
        robot_joints: Some(kino_robot::default_pose()),
        object: Some((box_at, 0.0)),
    })?;
    let mut wbc = KeyframeController::new(Model::g1(), WbcConfig::default())?;
    let dt = p.timestep();
    let (mut qpos, _) = p.configuration();
    wbc.enter(&qpos, None);
    // (has object, object z, duration, start time s).
    let z0 = box_at[2];
    let plan = [
        (true, z0, 4.5, 0.0),
        (true, z0 + 0.4, 2.5, 6.0),
        (true, z0, 2.5, 9.5),
        (false, z0, 2.5, 13.0),
        (false, z0, 2.0, 16.5),
    ];
    let end_s = 19.0;
    let n = (end_s / dt) as usize;
    let mut compute = Vec::with_capacity(n);
    let mut physics = Vec::with_capacity(n);
    let mut cmd = JointCommand::default();
    let (mut lift, mut pelvis_min) = (0.0f64, f64::MAX);
    let mut allocations = 0u64;
    for i in 0..n {
        let t = i as f64 * dt;
        let k = plan.iter().rposition(|g| t >= g.3).unwrap_or(0);
        let (has, oz, d, _) = plan[k];
        let goal = WbcGoal {
            id: k as u64 + 1,
            root_pos: DVec3::new(0.0, 0.0, 0.76),
            q: kino_robot::default_pose(),
            object_pos: DVec3::new(box_at[0], box_at[1], oz),
            has_object: has,
            duration_s: d,
        };
        let (q_now, dq) = p.configuration();
        qpos = q_now;
        let o = p
            .object_state()
            .ok_or_else(|| anyhow::anyhow!("the scene has no object"))?;
        let obj = WbcObject {
            pos: DVec3::new(
                f64::from(o.pos[0]),
                f64::from(o.pos[1]),
                f64::from(o.pos[2]),
            ),
            quat: o.quat.map(f64::from),
            half_extents: DVec3::from(BOX_HALF),
        };
        let input = WbcInput {
            qpos: &qpos,
            dq: &dq,
            goal: Some(&goal),
            object: Some(&obj),
            dt,
        };
        kino_rt::alloc::arm();
        let a0 = kino_rt::alloc::armed_allocations();
        let t0 = Instant::now();
        let out = *wbc.tick(&input);
        let el = t0.elapsed();
        allocations += kino_rt::alloc::armed_allocations() - a0;
        kino_rt::alloc::disarm();
        compute.push(el.as_secs_f64() * 1e6);
        out.write_into(&mut cmd);
        p.apply_command(&cmd);
        let t1 = Instant::now();
        p.step();
        physics.push(t1.elapsed().as_secs_f64() * 1e6);
        let (rp, _) = p.root_pose();
        pelvis_min = pelvis_min.min(rp[2]);
        if let Some(o) = p.object_state() {
            lift = lift.max(f64::from(o.pos[2]) - z0);
        }
    }
    let compute_us = Spread::of(&mut compute);
    Ok(WbcBenchReport {
        ticks: n,
        p99_fraction_of_period: compute_us.p99 / (dt * 1e6),
        compute_us,
        physics_step_us: Spread::of(&mut physics),
        allocations,
        counting_allocator: counting_installed(),
        box_lift_max_m: lift,
        pelvis_min_m: pelvis_min,
        pinned_cpu: cfg.cpu,
        affinity: rt.describe(),
    })
}
