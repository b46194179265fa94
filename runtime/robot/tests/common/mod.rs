//! Shared helpers of the kino_robot and kino_retarget tests: paths to the shared data, the Python venv, a small RNG.
#![allow(dead_code)]
use kino_robot::Model;
use std::path::PathBuf;

pub fn shared() -> PathBuf {
    kino_rt::shared_dir()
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

/// The workspace's seeded generator (PCG), for reproducible test configurations.
pub struct Rng(rand_pcg::Pcg64);
impl Rng {
    pub fn seeded(seed: u64) -> Rng {
        use rand::SeedableRng;
        Rng(rand_pcg::Pcg64::seed_from_u64(seed))
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        use rand::RngExt;
        lo + (hi - lo) * self.0.random::<f64>()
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
