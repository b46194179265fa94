//! A synthetic sample stream: the G1 standing on its default pose, the legs and the IMU moving a little (the
//! values need not be physically consistent: these tests exercise the code paths, not the accuracy).
#![allow(dead_code)]
use kino_estimator::Sample;

pub const DT: f64 = 0.002;

pub fn sample(k: usize) -> Sample {
    let t = k as f64 * DT;
    let mut q = kino_robot::default_pose();
    let mut dq = [0.0; 29];
    // Left hip pitch and knee swing slowly (lifting the left foot now and then), so contact changes too.
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let a = 0.25 * (0.5 - 0.5 * (w * t).cos());
    q[0] -= a;
    q[3] += 2.0 * a;
    dq[0] = -0.125 * w * (w * t).sin();
    dq[3] = 0.25 * w * (w * t).sin();
    let roll = 0.02 * (1.3 * t).sin();
    let (s, c) = (0.5 * roll).sin_cos();
    Sample {
        time_s: t,
        imu_quat: [c, s, 0.0, 0.0],
        gyro: [0.026 * (1.3 * t).cos(), 0.0, 0.0],
        accel: [0.1 * (3.0 * t).sin(), 0.0, 9.81],
        q,
        dq,
        contact: None,
    }
}
