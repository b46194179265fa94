//! The linear Kalman filter of the estimator: fixed-size (nalgebra `SMatrix`), no allocation.
//!
//! State (world frame, 12): IMU point position `p` (3), its velocity `v` (3), left and right foot point positions
//! (3 + 3). The structure follows the linear filter of the MIT Cheetah and of legged_control
//! (qiayuanl/legged_control, `legged_estimation/src/LinearKalmanFilter.cpp`, read at commit a7f381c): the process
//! integrates the IMU acceleration rotated to the world minus gravity, the feet stay where they are, and the
//! measurements per foot are its position relative to the base from leg kinematics (`p − f = −R·r_foot`), the
//! base velocity implied by a foot that does not move (`v = −R·(ω × r + J q̇)`) and the foot's height on flat
//! ground. That filter inflates the noise of a swing foot by a factor (100); this one drops the swing foot's
//! velocity and height measurements altogether and lets its position follow kinematics, and it applies the
//! measurements one scalar at a time (the noise is diagonal, so this is the same update), which needs no matrix
//! inverse.

use nalgebra::{SMatrix, SVector};

pub const N: usize = 12;
pub type Vec12 = SVector<f64, N>;
pub type Mat12 = SMatrix<f64, N, N>;
pub type Vec3 = nalgebra::Vector3<f64>;

/// Indices of the state blocks.
pub const P: usize = 0;
pub const V: usize = 3;
pub const FOOT: [usize; 2] = [6, 9];

/// The filter: state and covariance.
#[derive(Debug, Clone)]
pub struct Kf {
    pub x: Vec12,
    pub cov: Mat12,
}

/// Process noise per step, as variances per second (multiplied by dt).
#[derive(Debug, Clone, Copy)]
pub struct ProcessNoise {
    pub pos: f64,
    pub vel: f64,
    /// A foot in contact (slip).
    pub foot_stance: f64,
    /// A foot in the air (free: kinematics carries it).
    pub foot_swing: f64,
}

impl Kf {
    pub fn new() -> Self {
        Kf {
            x: Vec12::zeros(),
            cov: Mat12::identity(),
        }
    }

    pub fn pos(&self) -> Vec3 {
        self.x.fixed_rows::<3>(P).into_owned()
    }

    pub fn vel(&self) -> Vec3 {
        self.x.fixed_rows::<3>(V).into_owned()
    }

    pub fn foot(&self, i: usize) -> Vec3 {
        self.x.fixed_rows::<3>(FOOT[i]).into_owned()
    }

    /// `p += v dt + a dt²/2`, `v += a dt`, feet unchanged; `P = A P Aᵀ + Q dt`.
    pub fn predict(&mut self, accel_world: &Vec3, dt: f64, q: &ProcessNoise, stance: [bool; 2]) {
        for k in 0..3 {
            self.x[P + k] += self.x[V + k] * dt + 0.5 * accel_world[k] * dt * dt;
            self.x[V + k] += accel_world[k] * dt;
        }
        // A = I + dt·E with E mapping v into p: A P Aᵀ = P + dt (E P + P Eᵀ) + dt² E P Eᵀ, done by blocks.
        let c = &mut self.cov;
        let v_rows = c.fixed_view::<3, N>(V, 0) * dt;
        let mut p_rows = c.fixed_view_mut::<3, N>(P, 0);
        p_rows += v_rows;
        let v_cols = c.fixed_view::<N, 3>(0, V) * dt;
        let mut p_cols = c.fixed_view_mut::<N, 3>(0, P);
        p_cols += v_cols;
        for k in 0..3 {
            c[(P + k, P + k)] += q.pos * dt;
            c[(V + k, V + k)] += q.vel * dt;
            for (i, s) in stance.iter().enumerate() {
                c[(FOOT[i] + k, FOOT[i] + k)] += if *s { q.foot_stance } else { q.foot_swing } * dt;
            }
        }
    }

    /// One scalar measurement `y = Σ coef·x[idx] + noise(var)`. Returns the normalised innovation squared.
    pub fn update_scalar(&mut self, row: &[(usize, f64)], y: f64, var: f64) -> f64 {
        let mut pc = Vec12::zeros();
        let mut pred = 0.0;
        for &(i, c) in row {
            pc.axpy(c, &self.cov.column(i), 1.0);
            pred += c * self.x[i];
        }
        let mut s = var;
        for &(i, c) in row {
            s += c * pc[i];
        }
        let e = y - pred;
        let k = pc / s;
        self.x.axpy(e, &k, 1.0);
        // P ← P − k (P c)ᵀ, a rank-one downdate.
        self.cov.ger(-1.0, &k, &pc, 1.0);
        e * e / s
    }

    /// Keeps the covariance symmetric against rounding.
    pub fn symmetrize(&mut self) {
        for i in 0..N {
            for j in 0..i {
                let m = 0.5 * (self.cov[(i, j)] + self.cov[(j, i)]);
                self.cov[(i, j)] = m;
                self.cov[(j, i)] = m;
            }
        }
    }
}

impl Default for Kf {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(dt: f64) -> Mat12 {
        let mut a = Mat12::identity();
        for k in 0..3 {
            a[(P + k, V + k)] = dt;
        }
        a
    }

    #[test]
    fn the_blockwise_prediction_equals_a_p_a_transpose_plus_q() {
        let mut kf = Kf::new();
        for i in 0..N {
            for j in 0..N {
                kf.cov[(i, j)] = 1.0 / (1.0 + (i + 2 * j) as f64) + if i == j { 2.0 } else { 0.0 };
            }
        }
        kf.symmetrize();
        let before = kf.cov;
        let q = ProcessNoise {
            pos: 0.1,
            vel: 0.2,
            foot_stance: 0.3,
            foot_swing: 0.4,
        };
        let dt = 0.002;
        kf.predict(&Vec3::new(1.0, 2.0, 3.0), dt, &q, [true, false]);
        let mut want = a(dt) * before * a(dt).transpose();
        for k in 0..3 {
            want[(P + k, P + k)] += 0.1 * dt;
            want[(V + k, V + k)] += 0.2 * dt;
            want[(6 + k, 6 + k)] += 0.3 * dt;
            want[(9 + k, 9 + k)] += 0.4 * dt;
        }
        assert!((kf.cov - want).abs().max() < 1e-12);
        assert!((kf.x[V + 2] - 3.0 * dt).abs() < 1e-15);
        assert!((kf.x[P + 2] - 1.5 * dt * dt).abs() < 1e-15);
    }

    #[test]
    fn sequential_scalar_updates_equal_the_joint_update() {
        let mut kf = Kf::new();
        for i in 0..N {
            kf.cov[(i, i)] = 1.0 + i as f64 * 0.1;
            kf.x[i] = i as f64 * 0.01;
        }
        kf.cov[(0, 6)] = 0.3;
        kf.cov[(6, 0)] = 0.3;
        let mut joint = kf.clone();
        // Two rows: p_x − f_Lx = 0.5 (var 0.01), v_y = 0.2 (var 0.04).
        kf.update_scalar(&[(0, 1.0), (6, -1.0)], 0.5, 0.01);
        kf.update_scalar(&[(4, 1.0)], 0.2, 0.04);
        let mut c = SMatrix::<f64, 2, N>::zeros();
        c[(0, 0)] = 1.0;
        c[(0, 6)] = -1.0;
        c[(1, 4)] = 1.0;
        let r = SMatrix::<f64, 2, 2>::from_diagonal(&nalgebra::Vector2::new(0.01, 0.04));
        let y = nalgebra::Vector2::new(0.5, 0.2);
        let s = c * joint.cov * c.transpose() + r;
        let k = joint.cov * c.transpose() * s.try_inverse().unwrap();
        joint.x += k * (y - c * joint.x);
        joint.cov = (Mat12::identity() - k * c) * joint.cov;
        assert!((kf.x - joint.x).abs().max() < 1e-12);
        assert!((kf.cov - joint.cov).abs().max() < 1e-12);
    }
}
