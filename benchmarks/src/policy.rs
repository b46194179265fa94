//! `kino bench policy`: per-step latency of the walking LSTM and the KINO-layout MLP at batch 1 on one core,
//! next to onnxruntime (1 thread, Python package) on the same files in the same run; reduced-precision modes
//! with the action error they cost; the memory-bandwidth bound of each model.
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::stats::Spread;

use kino_policy::kernels::WeightPrecision;
use kino_policy::policy::{LoadOptions, Policy};
use kino_policy::PolicyError;
use kino_policy_reference::reference::{ort_bench, OrtTiming};
use kino_policy_reference::testpolicy::KinoTestPolicySpec;

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub walking_onnx: PathBuf,
    pub walking_contract: PathBuf,
    pub cache_dir: PathBuf,
    pub iters: usize,
    pub warmup: usize,
    /// CPU to pin the benchmark (and onnxruntime) to.
    pub cpu: Option<usize>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub min_us: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Variant {
    pub precision: &'static str,
    pub latency: Latency,
    /// onnxruntime p50 / this p50.
    pub speedup_vs_ort_p50: f64,
    pub weight_bytes: usize,
    /// Weight bytes / p50, GB/s.
    pub effective_gb_s: f64,
    /// Time to stream the weights once at the measured read bandwidth for a buffer of that size / p50.
    pub fraction_of_bandwidth_bound: f64,
    pub bandwidth_bound_us: f64,
    /// Max |action − f32 action| over the evaluation observations (0 for f32).
    pub max_abs_action_error: f64,
    /// That error divided by the range of the f32 actions over the same observations.
    pub action_error_over_range: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ModelReport {
    pub model: String,
    pub file: String,
    pub shape: String,
    pub macs: usize,
    pub onnxruntime: OrtTiming,
    pub variants: Vec<Variant>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub benchmark: &'static str,
    pub isa: &'static str,
    pub cpu: Option<usize>,
    pub iters: usize,
    pub note: &'static str,
    /// Read bandwidth measured over a buffer of the given size, GB/s.
    pub read_bandwidth_gb_s: Vec<(usize, f64)>,
    pub models: Vec<ModelReport>,
    pub goals: serde_json::Value,
}

fn pin(cpu: Option<usize>) {
    if let Some(c) = cpu {
        let _ = kino_rt::set_affinity(c);
    }
}

fn percentiles(mut t: Vec<f64>) -> Latency {
    let s = Spread::of(&mut t);
    Latency {
        p50_us: s.p50,
        p99_us: s.p99,
        max_us: s.max,
        min_us: t.first().copied().unwrap_or(0.0),
    }
}

/// Deterministic pseudo-random observations (the workspace's seeded PCG), uniform in [-1, 1).
fn observations(n: usize, dim: usize) -> Vec<Vec<f32>> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    (0..n)
        .map(|_| (0..dim).map(|_| rng.random_range(-1.0f32..1.0)).collect())
        .collect()
}

fn time_policy(p: &mut Policy, obs: &[Vec<f32>], iters: usize, warmup: usize) -> Latency {
    let mut a = vec![0.0; p.action_dim()];
    let mut t = Vec::with_capacity(iters);
    for k in 0..warmup + iters {
        let o = &obs[k % obs.len()];
        let t0 = Instant::now();
        p.step(o, &mut a);
        let dt = t0.elapsed();
        std::hint::black_box(&a);
        if k >= warmup {
            t.push(dt.as_secs_f64() * 1e6);
        }
    }
    percentiles(t)
}

/// Read bandwidth over a buffer of `bytes`, streamed repeatedly (the working set of one policy step).
pub fn read_bandwidth(bytes: usize) -> f64 {
    let n = (bytes / 4).max(1024);
    let buf: Vec<f32> = (0..n).map(|i| (i % 7) as f32).collect();
    let reps = (256 << 20) / (n * 4) + 4;
    let mut best = f64::MAX;
    for _ in 0..reps {
        let t0 = Instant::now();
        let mut acc = [0.0f32; 16];
        for c in buf.chunks_exact(16) {
            for k in 0..16 {
                acc[k] += c[k];
            }
        }
        std::hint::black_box(acc);
        best = best.min(t0.elapsed().as_secs_f64());
    }
    (n * 4) as f64 / best / 1e9
}

fn actions_of(p: &mut Policy, obs: &[Vec<f32>]) -> Vec<Vec<f32>> {
    p.reset();
    let mut a = vec![0.0; p.action_dim()];
    obs.iter()
        .map(|o| {
            p.step(o, &mut a);
            a.clone()
        })
        .collect()
}

fn model_report(
    name: &str,
    path: &Path,
    open: &dyn Fn(WeightPrecision) -> Result<Policy, PolicyError>,
    precisions: &[WeightPrecision],
    cfg: &BenchConfig,
    bw: &dyn Fn(usize) -> f64,
) -> Result<ModelReport, PolicyError> {
    // The baseline always runs: without the venv the benchmark fails, it never reports a missing comparison.
    let ort = ort_bench(path, cfg.iters, cfg.warmup, cfg.cpu)?;
    let mut exact = open(WeightPrecision::F32)?;
    let obs = observations(200, exact.obs_dim());
    let reference = actions_of(&mut exact, &obs);
    let (lo, hi) = reference
        .iter()
        .flatten()
        .fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    let range = (hi - lo) as f64;
    let mut variants = Vec::new();
    let summary = exact.executor().summary().clone();
    for &prec in precisions {
        let mut p = open(prec)?;
        let acts = actions_of(&mut p, &obs);
        let err = acts
            .iter()
            .flatten()
            .zip(reference.iter().flatten())
            .map(|(a, b)| (a - b).abs() as f64)
            .fold(0.0, f64::max);
        p.reset();
        let latency = time_policy(&mut p, &obs, cfg.iters, cfg.warmup);
        let bytes = p.executor().summary().weight_bytes;
        let bound = bytes as f64 / (bw(bytes) * 1e9) * 1e6;
        variants.push(Variant {
            precision: prec.name(),
            speedup_vs_ort_p50: ort.p50_us / latency.p50_us,
            weight_bytes: bytes,
            effective_gb_s: bytes as f64 / (latency.p50_us * 1e-6) / 1e9,
            fraction_of_bandwidth_bound: bound / latency.p50_us,
            bandwidth_bound_us: bound,
            max_abs_action_error: err,
            action_error_over_range: if range > 0.0 { err / range } else { 0.0 },
            latency,
        });
    }
    Ok(ModelReport {
        model: name.to_string(),
        file: path.display().to_string(),
        shape: summary.steps.join("; "),
        macs: summary.macs,
        onnxruntime: ort,
        variants,
    })
}

/// Runs the whole benchmark.
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, PolicyError> {
    pin(cfg.cpu);
    let spec = KinoTestPolicySpec::default();
    let kino_path = spec.ensure(&cfg.cache_dir)?;
    let mut bw_cache: std::cell::RefCell<Vec<(usize, f64)>> = Default::default();
    let bw = |bytes: usize| -> f64 {
        if let Some(&(_, g)) = bw_cache.borrow().iter().find(|(b, _)| *b == bytes) {
            return g;
        }
        let g = read_bandwidth(bytes);
        bw_cache.borrow_mut().push((bytes, g));
        g
    };
    let walking = model_report(
        "unitree_g1_walking_lstm",
        &cfg.walking_onnx,
        &|prec| {
            Policy::load_with_contract(
                &cfg.walking_onnx,
                &cfg.walking_contract,
                LoadOptions {
                    precision: Some(prec),
                    isa: None,
                },
            )
        },
        &[WeightPrecision::F32],
        cfg,
        &bw,
    )?;
    let kino = model_report(
        "kino_layout_mlp_UNTRAINED",
        &kino_path,
        &|prec| {
            Policy::load_with(
                &kino_path,
                LoadOptions {
                    precision: Some(prec),
                    isa: None,
                },
            )
        },
        &[
            WeightPrecision::F32,
            WeightPrecision::F16,
            WeightPrecision::Bf16,
        ],
        cfg,
        &bw,
    )?;
    let goals = serde_json::json!({
        "walking_lstm_f32_speedup_vs_ort": {"goal": 3.0, "measured": walking.variants[0].speedup_vs_ort_p50},
        "kino_mlp_f32_speedup_vs_ort": {"goal": 1.0, "measured": kino.variants[0].speedup_vs_ort_p50},
        "kino_mlp_f16_speedup_vs_ort": {"goal": 2.5, "measured": kino.variants[1].speedup_vs_ort_p50, "action_error_over_range": kino.variants[1].action_error_over_range, "error_goal": 1e-3},
        "kino_mlp_bf16_speedup_vs_ort": {"goal": 2.5, "measured": kino.variants[2].speedup_vs_ort_p50, "action_error_over_range": kino.variants[2].action_error_over_range, "error_goal": 1e-3},
    });
    Ok(BenchReport {
        benchmark: "policy",
        isa: kino_policy::kernels::Isa::detect().name(),
        cpu: cfg.cpu,
        iters: cfg.iters,
        note: "batch 1, one core; p99/max on a shared VM include hypervisor stalls, compare p50 ratios measured in the same run",
        read_bandwidth_gb_s: std::mem::take(bw_cache.get_mut()),
        models: vec![walking, kino],
        goals,
    })
}
