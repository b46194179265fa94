//! The base-state estimator (kino_estimator) against MuJoCo's ground truth, through the benchmark's harness
//! (`kino_benchmarks::estimator`): the holosoma FastSAC policy walks the 29-DoF G1 in MuJoCo, lockstep, and the
//! estimator runs on simulated robot sensing (MEMS IMU noise, bias and attitude drift, encoder noise), with its
//! own kinematic contact detection. Three sensor seeds each.
//!
//! Bounds: the goals are velocity RMSE ≤ 0.05 m/s and drift ≤ 3 % of the distance. Measured here (seeds
//! 1–5): RMSE 0.0136–0.0147 m/s, drift 0.28–0.80 %; the bounds below (0.02 m/s, 1.2 %) sit a little above what
//! was measured, so a regression shows long before the goals are at risk. Standing 20 s (measured): horizontal
//! error ≤ 8 mm, RMSE ≈ 0.007 m/s, mean error ≤ 0.0017 m/s per axis; bounds 0.02 m, 0.015 m/s, 0.003 m/s.
// The MuJoCo crate's test helpers (paths to ../shared) serve this test too.
#[path = "../../runtime/sim_mujoco/tests/common/mod.rs"]
mod common;
use kino_benchmarks::estimator::{run, EstimatorBenchConfig, EstimatorBenchReport};
use kino_sim::walk::Segment;

const SEEDS: [u64; 3] = [1, 2, 3];

fn print(what: &str, r: &EstimatorBenchReport) {
    println!(
        "{what} seed {}: vel RMSE {:.4} m/s (xy {:.4}, mean {:?}), drift {:.3} m of {:.2} m = {:.2} %, height RMSE \
         {:.4} m, yaw drift {:+.2} °/min (IMU's own {:+.2}° at the end), contact agreement {:.3}, update p50 \
         {:.1} µs p99 {:.1} µs, counters {:?}",
        r.seed,
        r.vel_rmse_mps,
        r.vel_rmse_xy_mps,
        r.vel_mean_err_mps.map(|v| (v * 1e4).round() / 1e4),
        r.pos_drift_m,
        r.distance_m,
        r.pos_drift_pct,
        r.height_rmse_m,
        r.yaw_drift_deg_per_min,
        r.imu_yaw_error_deg,
        r.contact_agreement,
        r.update_us.p50,
        r.update_us.p99,
        r.counters
    );
}

/// The estimate's yaw is the IMU's: its error at the end is the sensor model's own yaw error (nothing added).
fn yaw_error_deg(r: &EstimatorBenchReport) -> f64 {
    r.yaw_drift_deg_per_min * r.sim_seconds / 60.0
}

#[test]
fn walking_turning_and_stopping_the_estimate_tracks_the_truth() {
    for seed in SEEDS {
        let cfg = EstimatorBenchConfig::g1_walk(common::robot_29dof(), seed).unwrap();
        let r = run(&cfg).unwrap();
        print("vx 0.5 10 s, turn 8 s, stop 5 s", &r);
        assert!(!r.fell, "seed {seed}: the robot fell");
        assert_eq!(r.samples, 11_500, "seed {seed}: every 2 ms sample for 23 s");
        assert_eq!(r.counters.accepted, 11_500);
        assert!(
            r.distance_m > 6.0,
            "seed {seed}: walked only {:.2} m",
            r.distance_m
        );
        assert!(
            r.vel_rmse_mps <= 0.02,
            "seed {seed}: velocity RMSE {:.4} m/s",
            r.vel_rmse_mps
        );
        assert!(
            r.pos_drift_pct <= 1.2,
            "seed {seed}: drift {:.2} % ({:.3} m of {:.2} m)",
            r.pos_drift_pct,
            r.pos_drift_m,
            r.distance_m
        );
        for s in &r.segments {
            assert!(
                s.vel_rmse_mps <= 0.025,
                "seed {seed}: segment {:?}: RMSE {:.4}",
                s.command,
                s.vel_rmse_mps
            );
        }
        assert!(
            r.height_rmse_m <= 0.01,
            "seed {seed}: height RMSE {:.4} m",
            r.height_rmse_m
        );
        assert!(
            r.contact_agreement >= 0.9,
            "seed {seed}: contact agrees with MuJoCo's on {:.3} of the samples",
            r.contact_agreement
        );
        assert!(
            (yaw_error_deg(&r) - r.imu_yaw_error_deg).abs() <= 0.05,
            "seed {seed}: yaw error {:.3}° vs the IMU's {:.3}°",
            yaw_error_deg(&r),
            r.imu_yaw_error_deg
        );
    }
}

#[test]
fn standing_still_the_estimate_does_not_drift_beyond_its_noise() {
    for seed in SEEDS {
        let mut cfg = EstimatorBenchConfig::g1_walk(common::robot_29dof(), seed).unwrap();
        cfg.schedule = vec![Segment {
            seconds: 20.0,
            command: [0.0; 3],
        }];
        let r = run(&cfg).unwrap();
        print("standing 20 s", &r);
        assert!(!r.fell);
        assert!(
            r.pos_drift_m <= 0.02,
            "seed {seed}: {:.4} m off after 20 s standing",
            r.pos_drift_m
        );
        assert!(
            r.vel_rmse_mps <= 0.015,
            "seed {seed}: velocity RMSE {:.4} m/s standing",
            r.vel_rmse_mps
        );
        // The velocity's bias (its mean error) stays at millimetres per second: the accelerometer's bias (≈ 0.05
        // m/s² drawn) is held off by the feet; measured ≤ 0.0017 m/s.
        for (k, m) in r.vel_mean_err_mps.iter().enumerate() {
            assert!(
                m.abs() <= 0.003,
                "seed {seed}: axis {k} mean velocity error {m:.4} m/s standing"
            );
        }
        assert_eq!(
            r.counters.gated, 0,
            "seed {seed}: no foot measurement refused standing"
        );
    }
}
