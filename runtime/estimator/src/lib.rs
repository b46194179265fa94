//! The base-state estimator of the G1: a linear Kalman filter fusing the pelvis IMU (orientation, gyro,
//! accelerometer) with the leg kinematics of the feet in contact, in the style of the MIT Cheetah's and
//! legged_control's linear filter ([`filter`]). Output: root position, orientation, base linear velocity in the
//! body frame, covariance diagonal ([`Estimate`]). Allocation-free per update.
//!
//! [`sensors`] turns a simulator's ground truth into robot-like sensing (MEMS IMU noise and bias, encoder noise),
//! so the estimator can be validated against the truth (`kino bench estimator`, `benchmarks/tests/estimator.rs`).
//!
//! ```
//! use kino_estimator::{Estimator, EstimatorConfig, Sample};
//! let mut est = Estimator::g1(EstimatorConfig::default()).unwrap();
//! let mut s = Sample {
//!     time_s: 0.0,
//!     imu_quat: [1.0, 0.0, 0.0, 0.0],
//!     gyro: [0.0; 3],
//!     accel: [0.0, 0.0, 9.81],
//!     q: kino_robot::default_pose(),
//!     dq: [0.0; 29],
//!     contact: None,
//! };
//! for k in 0..500 {
//!     s.time_s = k as f64 * 0.002;
//!     est.update(&s).unwrap();
//! }
//! let e = est.estimate();
//! assert!(e.valid && e.foot_contact == [true, true]);
//! assert!(e.base_lin_vel.iter().all(|v| v.abs() < 1e-6));
//! assert!((e.root_pos[2] - 0.76).abs() < 0.05, "standing height {}", e.root_pos[2]);
//! ```

pub mod estimator;
pub mod filter;
pub mod sensors;

pub use estimator::{
    ContactConfig, Counters, Estimate, Estimator, EstimatorConfig, EstimatorError, Rejection,
    Sample,
};
pub use sensors::{EncoderNoise, ImuNoise, ImuReading, SimulatedSensors};
