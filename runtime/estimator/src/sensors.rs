//! Robot-like sensing for simulation: the ground truth of a physics engine turned into what a G1 reports — a
//! MEMS IMU (white noise, a bias left over from the start-up calibration plus its random walk, and the IMU's own
//! attitude output, whose tilt error wanders and whose yaw integrates the gyro's bias) and noisy joint encoders.
//! One seeded generator (PCG) makes a run reproducible.
//!
//! The figures are **assumed**, typical of a consumer-grade MEMS IMU (the order of the Bosch BMI088 data sheet:
//! gyro noise density 0.014 °/s/√Hz, accelerometer ≈ 175 µg/√Hz); the part in the G1's pelvis and its figures are
//! not known here. The bias and encoder figures are assumptions too, stated in [`ImuNoise::default`] and
//! [`EncoderNoise::default`]. A white-noise density `n` becomes a per-sample standard deviation `n / √dt`.

use glam::{DQuat, DVec3};
use kino_robot::{quat_wxyz, NUM_JOINTS};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// The IMU's error model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImuNoise {
    /// Gyro white noise, rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Gyro bias left after the start-up calibration (drawn once per axis), rad/s, and its random walk, rad/s/√s.
    pub gyro_bias_sigma: f64,
    pub gyro_bias_walk: f64,
    /// Accelerometer white noise, m/s²/√Hz; residual bias, m/s²; its random walk, m/s²/√s.
    pub accel_noise_density: f64,
    pub accel_bias_sigma: f64,
    pub accel_bias_walk: f64,
    /// Tilt (roll, pitch) error of the IMU's attitude output: a first-order Gauss–Markov process, rad, s.
    pub tilt_error_sigma: f64,
    pub tilt_error_tau_s: f64,
}

impl Default for ImuNoise {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        ImuNoise {
            gyro_noise_density: 0.014 * deg,
            // 0.03 °/s: a residual after averaging the gyro for a few seconds at rest; it is also the yaw drift
            // rate of the IMU's attitude (≈ 1.8 °/min at 1 σ).
            gyro_bias_sigma: 0.03 * deg,
            gyro_bias_walk: 1e-5,
            accel_noise_density: 175e-6 * 9.81,
            // ≈ 5 mg.
            accel_bias_sigma: 0.05,
            accel_bias_walk: 1e-4,
            tilt_error_sigma: 0.3 * deg,
            tilt_error_tau_s: 2.0,
        }
    }
}

/// Joint encoder noise (white), rad and rad/s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EncoderNoise {
    pub q_sigma: f64,
    pub dq_sigma: f64,
}

impl Default for EncoderNoise {
    fn default() -> Self {
        // Assumed: a few encoder counts of angle; motor-side rate estimates are noisier.
        EncoderNoise {
            q_sigma: 5e-4,
            dq_sigma: 0.03,
        }
    }
}

/// One IMU reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Attitude, world ← IMU, w x y z.
    pub quat: [f64; 4],
    pub gyro: [f64; 3],
    pub accel: [f64; 3],
}

/// The simulated sensors of one robot.
#[derive(Debug, Clone)]
pub struct SimulatedSensors {
    rng: Pcg64,
    imu: ImuNoise,
    enc: EncoderNoise,
    gyro_bias: DVec3,
    accel_bias: DVec3,
    tilt: [f64; 2],
    yaw_error: f64,
}

impl SimulatedSensors {
    /// Draws the biases from `seed`.
    pub fn new(seed: u64, imu: ImuNoise, enc: EncoderNoise) -> Self {
        let mut s = SimulatedSensors {
            rng: Pcg64::seed_from_u64(seed),
            imu,
            enc,
            gyro_bias: DVec3::ZERO,
            accel_bias: DVec3::ZERO,
            tilt: [0.0; 2],
            yaw_error: 0.0,
        };
        s.gyro_bias = s.normal3() * imu.gyro_bias_sigma;
        s.accel_bias = s.normal3() * imu.accel_bias_sigma;
        s.tilt = [
            s.normal() * imu.tilt_error_sigma,
            s.normal() * imu.tilt_error_sigma,
        ];
        s
    }

    /// A standard normal draw (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u1: f64 = 1.0 - self.rng.random::<f64>();
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn normal3(&mut self) -> DVec3 {
        DVec3::new(self.normal(), self.normal(), self.normal())
    }

    pub fn gyro_bias(&self) -> [f64; 3] {
        self.gyro_bias.to_array()
    }

    pub fn accel_bias(&self) -> [f64; 3] {
        self.accel_bias.to_array()
    }

    /// The yaw error of the attitude output so far, rad.
    pub fn yaw_error(&self) -> f64 {
        self.yaw_error
    }

    /// One IMU reading from the truth `dt` after the previous one: attitude (world ← IMU, w x y z), angular
    /// velocity (IMU frame) and specific force (IMU frame).
    pub fn imu(&mut self, dt: f64, quat: [f64; 4], gyro: [f64; 3], accel: [f64; 3]) -> ImuReading {
        let n = self.imu;
        let sq = dt.sqrt();
        let gyro_step = self.normal3() * n.gyro_bias_walk * sq;
        let accel_step = self.normal3() * n.accel_bias_walk * sq;
        self.gyro_bias += gyro_step;
        self.accel_bias += accel_step;
        let gyro_noise = self.normal3() * n.gyro_noise_density / sq;
        let accel_noise = self.normal3() * n.accel_noise_density / sq;
        let g = DVec3::from(gyro) + self.gyro_bias + gyro_noise;
        let a = DVec3::from(accel) + self.accel_bias + accel_noise;
        // The IMU's attitude filter corrects roll and pitch from gravity (what is left wanders), but integrates the
        // measured yaw rate: its yaw error grows with the z-axis bias and noise.
        let decay = (-dt / n.tilt_error_tau_s).exp();
        let drive = n.tilt_error_sigma * (1.0 - decay * decay).sqrt();
        for k in 0..2 {
            self.tilt[k] = self.tilt[k] * decay + drive * self.normal();
        }
        self.yaw_error += (self.gyro_bias.z + gyro_noise.z) * dt;
        let q_true = quat_wxyz(quat).normalize();
        let q = DQuat::from_rotation_z(self.yaw_error)
            * q_true
            * DQuat::from_scaled_axis(DVec3::new(self.tilt[0], self.tilt[1], 0.0));
        ImuReading {
            quat: [q.w, q.x, q.y, q.z],
            gyro: g.to_array(),
            accel: a.to_array(),
        }
    }

    /// Encoder readings of joint angles and rates.
    pub fn encoders(
        &mut self,
        q: &[f64; NUM_JOINTS],
        dq: &[f64; NUM_JOINTS],
    ) -> ([f64; NUM_JOINTS], [f64; NUM_JOINTS]) {
        let mut qo = *q;
        let mut dqo = *dq;
        for i in 0..NUM_JOINTS {
            qo[i] += self.normal() * self.enc.q_sigma;
            dqo[i] += self.normal() * self.enc.dq_sigma;
        }
        (qo, dqo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_readings_and_another_seed_other_ones() {
        let read = |seed| {
            let mut s = SimulatedSensors::new(seed, ImuNoise::default(), EncoderNoise::default());
            (0..10)
                .map(|_| s.imu(0.002, [1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0, 0.0, 9.81]))
                .last()
                .unwrap()
        };
        assert_eq!(read(7), read(7));
        assert_ne!(read(7), read(8));
    }

    #[test]
    fn gyro_noise_has_the_configured_density_and_yaw_error_follows_the_bias() {
        let imu = ImuNoise {
            gyro_bias_walk: 0.0,
            ..ImuNoise::default()
        };
        let mut s = SimulatedSensors::new(3, imu, EncoderNoise::default());
        let dt = 0.002;
        let n = 50_000;
        let bias = s.gyro_bias();
        let mut sum2 = 0.0;
        for _ in 0..n {
            let r = s.imu(dt, [1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0, 0.0, 9.81]);
            sum2 += (r.gyro[0] - bias[0]).powi(2);
        }
        let sigma = (sum2 / n as f64).sqrt();
        let want = imu.gyro_noise_density / dt.sqrt();
        assert!((sigma / want - 1.0).abs() < 0.03, "{sigma} vs {want}");
        // 100 s: the yaw error is the bias times the time, plus an angle random walk far smaller than it here.
        let expect = bias[2] * n as f64 * dt;
        let walk = imu.gyro_noise_density * (n as f64 * dt).sqrt();
        assert!(
            (s.yaw_error() - expect).abs() < 4.0 * walk,
            "{} vs {expect}",
            s.yaw_error()
        );
    }
}
