//! Shared helpers of the kino_robot and kino_retarget tests: paths to the shared data, the Python venv, a small RNG.
#![allow(dead_code)]
use kino_robot::Model;
use std::path::PathBuf;

pub fn shared() -> PathBuf {
    std::env::var_os("KINO_SHARED")
        .map(Into::into)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared").into())
}

/// The workspace's Python (env KINO_PYTHON or `<workspace>/.venv/bin/python`); missing is a failure.
pub fn python() -> PathBuf {
    let p: PathBuf = std::env::var_os("KINO_PYTHON")
        .map(Into::into)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../.venv/bin/python").into());
    assert!(
        p.exists(),
        "Python venv not found at {} — run tools/setup",
        p.display()
    );
    p
}

/// SplitMix64: deterministic, dependency-free randomness for reproducible test configurations.
pub struct Rng(pub u64);
impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform(1e-12, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A random configuration: root anywhere within a few metres, uniformly random orientation, joints uniform
/// inside their limits.
pub fn random_qpos(model: &Model, rng: &mut Rng) -> Vec<f64> {
    let mut q = model.qpos_zero();
    for x in q.iter_mut().take(3) {
        *x = rng.uniform(-2.0, 2.0);
    }
    let mut quat = [rng.normal(), rng.normal(), rng.normal(), rng.normal()];
    let n = quat.iter().map(|x| x * x).sum::<f64>().sqrt();
    quat.iter_mut().for_each(|x| *x /= n);
    q[3..7].copy_from_slice(&quat);
    for j in &model.joints {
        q[j.qpos] = rng.uniform(j.lower, j.upper);
    }
    q
}
