//! `kino bench sim`: lockstep throughput of the MuJoCo plant with the walking policy in the loop.
use kino_policy::{LoadOptions, Policy};
use kino_sim::walk::{run_schedule, Segment, WalkError, Walker};
use kino_sim_mujoco::{Mode, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// One robot to benchmark.
#[derive(Debug, Clone)]
pub struct BenchCase {
    pub name: String,
    pub scene: SceneSpec,
    pub robot: RobotConfig,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub cases: Vec<BenchCase>,
    pub policy: PathBuf,
    pub meta: PathBuf,
    /// Simulated seconds per case (walking at vx 0.5 m/s).
    pub seconds: f64,
}

/// Figures of one case.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    pub name: String,
    pub nq: usize,
    pub nv: usize,
    /// Physics steps per wall-clock second with the policy in the loop (state, observation, policy every 10th).
    pub steps_per_s: f64,
    /// Simulated seconds per wall-clock second with the policy in the loop.
    pub realtime_factor: f64,
    /// Simulated seconds per second of this thread's CPU time: the one-core figure, independent of other
    /// load on the machine (the shared 2-core build machine makes wall-clock figures noisy).
    pub realtime_factor_cpu: f64,
    /// Physics alone (PD + mj_step, no state or policy), steps per second.
    pub physics_only_steps_per_s: f64,
    pub steps: u64,
    pub policy_steps: u64,
    pub fell: bool,
}

/// The whole benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub mujoco: String,
    pub timestep_s: f64,
    pub seconds_per_case: f64,
    /// The project's goal: ≥ 10× real time on one core for the 29-DoF G1.
    pub goal_realtime_factor: f64,
    pub results: Vec<BenchResult>,
}

/// Run every case once (single thread).
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, WalkError> {
    let mut results = Vec::new();
    let mut dt = 0.0;
    for case in &cfg.cases {
        let policy = Policy::load_with_contract(&cfg.policy, &cfg.meta, LoadOptions::default())
            .map_err(|e| WalkError::Policy(e.to_string()))?;
        let plant = MujocoPlant::load(&case.scene, case.robot.clone(), PlantOptions::default())?;
        dt = plant.timestep();
        let (nq, nv) = (
            plant.model().ffi().nq as usize,
            plant.model().ffi().nv as usize,
        );
        let mut walker = Walker::new(plant, policy)?;
        let cpu0 = thread_cpu_s();
        let rep = run_schedule(
            &mut walker,
            &[Segment {
                seconds: cfg.seconds,
                command: [0.5, 0.0, 0.0],
            }],
            Mode::Lockstep,
        );

        let cpu = thread_cpu_s() - cpu0;
        // Physics alone from the same start: hold command, PD + mj_step.
        let plant = walker.plant_mut();
        plant.reset();
        let hold = plant.hold_command();
        plant.apply_command(&hold);
        let n = rep.steps;
        let t0 = Instant::now();
        for _ in 0..n {
            plant.step();
        }
        let phys = n as f64 / t0.elapsed().as_secs_f64();
        results.push(BenchResult {
            name: case.name.clone(),
            nq,
            nv,
            steps_per_s: rep.steps as f64 / rep.wall_seconds,
            realtime_factor: rep.realtime_factor,
            realtime_factor_cpu: rep.sim_seconds / cpu.max(1e-9),
            physics_only_steps_per_s: phys,
            steps: rep.steps,
            policy_steps: rep.policy_steps,
            fell: rep.fell,
        });
    }
    Ok(BenchReport {
        mujoco: kino_sim_mujoco::mujoco_version().to_string(),
        timestep_s: dt,
        seconds_per_case: cfg.seconds,
        goal_realtime_factor: 10.0,
        results,
    })
}

/// CPU time of the calling thread, s.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_THREAD_CPUTIME_ID exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}
