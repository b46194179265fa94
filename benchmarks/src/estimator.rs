//! `kino bench estimator`: the base-state estimator (kino_estimator) against MuJoCo's ground truth. A walking
//! policy walks the 29-DoF G1 in MuJoCo, lockstep, in process; every physics step (500 Hz) the truth is turned
//! into robot-like sensing (MEMS IMU noise and bias, the IMU's own attitude with its yaw drift, encoder noise;
//! `kino_estimator::sensors`, seeded) and fed to the estimator, and the estimate is compared with the truth.
//! The policy itself still sees ground truth: this measures the estimator, not the loop with it.
//!
//! Figures: base velocity RMSE (pelvis frame, 3-D), position drift over the distance walked, yaw drift per
//! minute (the IMU's own: the estimator takes the attitude from the IMU, so it is what the sensor model puts in,
//! reported to show it passes through unchanged), update compute time. The validation test
//! (`benchmarks/tests/estimator.rs`) runs the same harness.

use std::path::PathBuf;

use ipc_schemas::geom::quat_yaw;
use kino_estimator::{
    Counters, EncoderNoise, Estimator, EstimatorConfig, ImuNoise, Sample, SimulatedSensors,
};
use kino_policy::{LoadOptions, Policy};
use kino_sim::walk::{Segment, WalkError, Walker};
use kino_sim_mujoco::{MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
use serde::Serialize;

use crate::stats::Spread;

/// Where contact comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ContactSource {
    /// The estimator's own kinematic detection (what the robot has).
    Kinematic,
    /// MuJoCo's foot contacts (a diagnostic: how much contact detection costs).
    Truth,
}

/// What to run.
#[derive(Debug, Clone)]
pub struct EstimatorBenchConfig {
    pub policy: PathBuf,
    pub contract: PathBuf,
    pub scene: SceneSpec,
    pub robot: RobotConfig,
    /// Seconds at zero command before the estimator starts: the scene drops the robot from its initial pose a
    /// little above the floor with its legs moving to the default pose (a start the robot never makes; it starts
    /// the estimator standing).
    pub settle_s: f64,
    /// Velocity commands (vx, vy, wz) and their durations.
    pub schedule: Vec<Segment>,
    /// Seed of the simulated sensors.
    pub seed: u64,
    pub imu: ImuNoise,
    pub encoders: EncoderNoise,
    pub estimator: EstimatorConfig,
    pub contact: ContactSource,
    /// CPU to pin the run to (timing).
    pub cpu: Option<usize>,
    /// Keep one [`TraceRow`] per sample in the report (for plots and tuning).
    pub trace: bool,
}

/// One sample of a traced run: truth and estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceRow {
    pub t: f64,
    pub vel_true: [f64; 3],
    pub vel_est: [f64; 3],
    pub pos_true: [f64; 3],
    pub pos_est: [f64; 3],
    pub contact_true: [bool; 2],
    pub contact_est: [bool; 2],
}

impl EstimatorBenchConfig {
    /// The holosoma FastSAC policy walking the 29-DoF G1 (`shared/robots/g1/g1_mjlab_nomesh.xml`) in the flat
    /// scene with the scene's robot configuration, the issue's schedule, default noise and filter, kinematic
    /// contact.
    pub fn g1_walk(robot_mjcf: PathBuf, seed: u64) -> Result<Self, WalkError> {
        use kino_policy::holosoma::{contract_path, HolosomaLoco};
        let dir = kino_sim_mujoco::scenes_dir();
        Ok(EstimatorBenchConfig {
            policy: kino_policy_reference::holosoma::onnx(HolosomaLoco::FastSac)
                .map_err(|e| WalkError::Policy(e.to_string()))?,
            contract: contract_path(),
            scene: SceneSpec::with_robot(dir.join("g1_flat.xml"), robot_mjcf),
            robot: RobotConfig::from_file(&dir.join("g1_29dof.toml"))?,
            settle_s: 1.0,
            schedule: issue_schedule(),
            seed,
            imu: ImuNoise::default(),
            encoders: EncoderNoise::default(),
            estimator: EstimatorConfig::default(),
            contact: ContactSource::Kinematic,
            cpu: None,
            trace: false,
        })
    }
}

/// The walk of the issue: vx 0.5 m/s for 10 s, a turn, a stop.
pub fn issue_schedule() -> Vec<Segment> {
    let seg = |seconds, command| Segment { seconds, command };
    vec![
        seg(10.0, [0.5, 0.0, 0.0]),
        seg(8.0, [0.4, 0.0, 0.4]),
        seg(5.0, [0.0, 0.0, 0.0]),
    ]
}

/// Error figures of one stretch of the run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SegmentErrors {
    pub seconds: f64,
    pub command: [f64; 3],
    pub vel_rmse_mps: f64,
    /// Distance walked (truth, horizontal path length) and how far the estimate's horizontal position moved
    /// away from the truth over the stretch, m.
    pub distance_m: f64,
    pub pos_drift_m: f64,
}

/// The benchmark's figures.
#[derive(Debug, Clone, Serialize)]
pub struct EstimatorBenchReport {
    /// Base linear velocity (pelvis frame, 3-D) RMSE over the whole run, m/s; horizontal part; worst sample.
    pub vel_rmse_mps: f64,
    pub vel_rmse_xy_mps: f64,
    pub vel_err_max_mps: f64,
    /// Mean error (pelvis frame): the bias part of the RMSE, m/s.
    pub vel_mean_err_mps: [f64; 3],
    /// Horizontal distance walked (truth path length), m; horizontal position error at the end, m; its ratio, %.
    pub distance_m: f64,
    pub pos_drift_m: f64,
    pub pos_drift_pct: f64,
    /// RMS error of the pelvis height, m.
    pub height_rmse_m: f64,
    /// Estimated minus true yaw at the end, per minute of the run; the IMU model's own yaw error at the end.
    pub yaw_drift_deg_per_min: f64,
    pub imu_yaw_error_deg: f64,
    /// Compute per update, µs (and its p50 / p99 again, flat).
    pub update_us: Spread,
    pub update_p50_us: f64,
    pub update_p99_us: f64,
    /// Samples whose contact (both feet) agrees with MuJoCo's.
    pub contact_agreement: f64,
    pub segments: Vec<SegmentErrors>,
    pub samples: u64,
    pub sim_seconds: f64,
    pub fell: bool,
    pub counters: Counters,
    pub seed: u64,
    pub contact_source: ContactSource,
    /// The drawn IMU biases: gyro °/s, accelerometer m/s².
    pub gyro_bias_dps: [f64; 3],
    pub accel_bias_mps2: [f64; 3],
    pub imu: ImuNoise,
    pub encoders: EncoderNoise,
    /// The issue's goals, for the reader: velocity RMSE, drift %, p99 µs.
    pub goal_vel_rmse_mps: f64,
    pub goal_pos_drift_pct: f64,
    pub goal_update_p99_us: f64,
    pub pinned_cpu: Option<usize>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub trace: Vec<TraceRow>,
}

fn f64x3(a: [f32; 3]) -> [f64; 3] {
    a.map(f64::from)
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Runs the walk once and measures.
pub fn run(cfg: &EstimatorBenchConfig) -> Result<EstimatorBenchReport, WalkError> {
    if let Some(c) = cfg.cpu {
        kino_rt::set_affinity(c);
    }
    let policy = Policy::load_with_contract(&cfg.policy, &cfg.contract, LoadOptions::default())
        .map_err(|e| WalkError::Policy(e.to_string()))?;
    let plant = MujocoPlant::load(&cfg.scene, cfg.robot.clone(), PlantOptions::default())?;
    let dt = plant.timestep();
    let mut walker = Walker::new(plant, policy)?;
    let mut est =
        Estimator::g1(cfg.estimator).map_err(|e| WalkError::Policy(format!("estimator: {e}")))?;
    let mut sensors = SimulatedSensors::new(cfg.seed, cfg.imu, cfg.encoders);
    walker.velocity_command = [0.0; 3];
    for _ in 0..(cfg.settle_s / dt).round() as usize {
        walker.tick();
    }
    let (p0, _) = walker.plant().root_pose();
    est.reset([p0[0], p0[1]]);

    let total: usize = cfg
        .schedule
        .iter()
        .map(|s| (s.seconds / dt).round() as usize)
        .sum();
    let mut update_us = Vec::with_capacity(total);
    let (mut sum_v2, mut sum_vxy2, mut max_v, mut sum_h2) = (0.0, 0.0, 0.0f64, 0.0);
    let mut sum_v = [0.0; 3];
    let mut contact_same = 0u64;
    let mut n = 0u64;
    let mut distance = 0.0;
    let mut last_true = p0;
    let mut fell = false;
    let mut segments = Vec::with_capacity(cfg.schedule.len());
    let mut last_err = [0.0; 3];
    let mut trace = Vec::with_capacity(if cfg.trace { total } else { 0 });
    for seg in &cfg.schedule {
        walker.velocity_command = seg.command;
        let steps = (seg.seconds / dt).round() as usize;
        let (mut seg_v2, mut seg_n, mut seg_dist) = (0.0, 0u64, 0.0);
        let err_start = last_err;
        for _ in 0..steps {
            walker.tick();
            let plant = walker.plant();
            let state = walker.state();
            let (imu_q, gyro) = plant.imu();
            let reading = sensors.imu(dt, imu_q, gyro, f64x3(state.accel));
            let (q, dq) = plant.joint_state();
            let (q, dq) = sensors.encoders(&q, &dq);
            let truth_contact = plant.contacts().feet;
            let sample = Sample {
                time_s: plant.time(),
                imu_quat: reading.quat,
                gyro: reading.gyro,
                accel: reading.accel,
                q,
                dq,
                contact: (cfg.contact == ContactSource::Truth).then_some(truth_contact),
            };
            let t0 = kino_rt::now_ns();
            let ok = est.update(&sample).is_ok();
            let t1 = kino_rt::now_ns();
            update_us.push((t1 - t0) as f64 / 1000.0);
            let (pos, _) = plant.root_pose();
            if pos[2] < 0.5 {
                fell = true;
            }
            if !ok {
                continue;
            }
            let e = est.estimate();
            let v_true = f64x3(state.base_lin_vel);
            let ev: [f64; 3] = std::array::from_fn(|k| e.base_lin_vel[k] - v_true[k]);
            let e2 = ev.iter().map(|x| x * x).sum::<f64>();
            sum_v2 += e2;
            seg_v2 += e2;
            sum_vxy2 += ev[0] * ev[0] + ev[1] * ev[1];
            for k in 0..3 {
                sum_v[k] += ev[k];
            }
            max_v = max_v.max(e2.sqrt());
            sum_h2 += (e.root_pos[2] - pos[2]).powi(2);
            contact_same += u64::from(e.foot_contact == truth_contact);
            n += 1;
            seg_n += 1;
            let step = dist(&pos, &last_true);
            distance += step;
            seg_dist += step;
            last_true = pos;
            last_err = [e.root_pos[0] - pos[0], e.root_pos[1] - pos[1], 0.0];
            if cfg.trace {
                trace.push(TraceRow {
                    t: sample.time_s,
                    vel_true: v_true,
                    vel_est: e.base_lin_vel,
                    pos_true: pos,
                    pos_est: e.root_pos,
                    contact_true: truth_contact,
                    contact_est: e.foot_contact,
                });
            }
        }
        segments.push(SegmentErrors {
            seconds: seg.seconds,
            command: seg.command,
            vel_rmse_mps: if seg_n > 0 {
                (seg_v2 / seg_n as f64).sqrt()
            } else {
                0.0
            },
            distance_m: seg_dist,
            pos_drift_m: dist(&last_err, &err_start),
        });
    }
    let e = *est.estimate();
    let (pos, quat) = walker.plant().root_pose();
    let drift = (e.root_pos[0] - pos[0]).hypot(e.root_pos[1] - pos[1]);
    let mut yaw_err = quat_yaw(&e.root_quat) - quat_yaw(&quat);
    yaw_err -= (yaw_err / std::f64::consts::TAU).round() * std::f64::consts::TAU;
    let sim_seconds = total as f64 * dt;
    let nn = n.max(1) as f64;
    let update_us = Spread::of(&mut update_us);
    Ok(EstimatorBenchReport {
        vel_rmse_mps: (sum_v2 / nn).sqrt(),
        vel_rmse_xy_mps: (sum_vxy2 / nn).sqrt(),
        vel_err_max_mps: max_v,
        vel_mean_err_mps: sum_v.map(|v| v / nn),
        distance_m: distance,
        pos_drift_m: drift,
        pos_drift_pct: if distance > 0.0 {
            100.0 * drift / distance
        } else {
            0.0
        },
        height_rmse_m: (sum_h2 / nn).sqrt(),
        yaw_drift_deg_per_min: yaw_err.to_degrees() / (sim_seconds / 60.0),
        imu_yaw_error_deg: sensors.yaw_error().to_degrees(),
        update_us,
        update_p50_us: update_us.p50,
        update_p99_us: update_us.p99,
        contact_agreement: contact_same as f64 / nn,
        segments,
        samples: n,
        sim_seconds,
        fell,
        counters: *est.counters(),
        seed: cfg.seed,
        contact_source: cfg.contact,
        gyro_bias_dps: sensors.gyro_bias().map(f64::to_degrees),
        accel_bias_mps2: sensors.accel_bias(),
        imu: cfg.imu,
        encoders: cfg.encoders,
        goal_vel_rmse_mps: 0.05,
        goal_pos_drift_pct: 3.0,
        goal_update_p99_us: 20.0,
        pinned_cpu: cfg.cpu,
        trace,
    })
}
