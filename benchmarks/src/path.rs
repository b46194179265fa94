//! `kino bench path`: timing of a whole plan (path, dense samples, goal selection) and of the path
//! computation alone, next to the `dubins_paths` crate computing the same shortest paths in the same run.

use dubins_paths::f64::{DubinsPath as RefPath, PosRot};
use kino_path_planner::dubins;
use kino_path_planner::geom::Pose2;
use kino_path_planner::planner::{Limits, PlanError, Planner};
use rand::{RngExt, SeedableRng};
use std::hint::black_box;
use std::time::Instant;

use crate::stats::Spread;

/// What to measure.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BenchConfig {
    /// Random start/goal pairs.
    pub pairs: usize,
    /// Goals lie within this distance of their start (m).
    pub radius_m: f64,
    /// Passes over the pair set (timings of all passes are pooled).
    pub passes: usize,
    pub seed: u64,
    pub limits: Limits,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            pairs: 20_000,
            radius_m: 5.0,
            passes: 3,
            seed: 0x6b69_6e6f,
            limits: Limits::default(),
        }
    }
}

/// Latency quantiles in microseconds.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    /// Per-call time without per-call clock reads: the pairs are timed in chunks of [`CHUNK`] calls and
    /// this is the median over chunks of the chunk's mean, µs. The median keeps hypervisor stalls of
    /// tens of ms (see notes) out of it; the per-call quantiles include ~2 clock reads each.
    pub chunk_median_us: f64,
}

/// Agreement between the two Dubins implementations over the benchmark's pairs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Agreement {
    pub compared: usize,
    pub same_word: usize,
    /// Largest difference of a segment length (m).
    pub max_segment_diff_m: f64,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BenchReport {
    pub bench: String,
    pub config: BenchConfig,
    /// Ours: validate + arc/Dubins + dense sampling + greedy selection.
    pub full_plan: Stats,
    /// Ours: shortest Dubins path only.
    pub dubins_ours: Stats,
    /// `dubins_paths` 3.3.0 `DubinsPath::shortest_from` on the same pairs (baseline).
    pub dubins_reference: Stats,
    /// `dubins_paths`: shortest path plus `sample_many` at the same step (allocates its Vec).
    pub reference_path_and_samples: Stats,
    /// Plans that used the arc / a Dubins path.
    pub arcs: usize,
    pub dubins: usize,
    pub mean_goals: f64,
    pub mean_samples: f64,
    pub agreement: Agreement,
    /// Goal: a whole plan in ≤ 20 µs p99.
    pub goal_full_plan_p99_us: f64,
    pub meets_full_plan_goal: bool,
    /// Reference p50 / ours p50 for the path computation (≥ 1: ours no slower).
    pub path_speedup_p50: f64,
    pub path_speedup_chunk_median: f64,
    pub meets_path_goal: bool,
}

/// Random start poses in a 10 m square and goals uniform in the disc of `radius` around them, with
/// uniform headings.
pub fn random_pairs(n: usize, radius: f64, seed: u64) -> Vec<(Pose2, Pose2)> {
    use core::f64::consts::PI;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let s = Pose2::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-PI..PI),
            );
            let r = radius * rng.random::<f64>().sqrt();
            let a: f64 = rng.random_range(-PI..PI);
            let g = Pose2::new(
                s.x + r * a.cos(),
                s.y + r * a.sin(),
                rng.random_range(-PI..PI),
            );
            (s, g)
        })
        .collect()
}

/// Calls per chunk of the chunked timing.
pub const CHUNK: usize = 64;

fn stats(ns: Vec<u64>, mut chunk_means_ns: Vec<f64>) -> Stats {
    let mut us: Vec<f64> = ns.iter().map(|&n| n as f64 / 1e3).collect();
    let s = Spread::of(&mut us);
    Stats {
        p50_us: s.p50,
        p99_us: s.p99,
        max_us: s.max,
        chunk_median_us: if chunk_means_ns.is_empty() {
            0.0
        } else {
            chunk_means_ns.sort_unstable_by(f64::total_cmp);
            chunk_means_ns[chunk_means_ns.len() / 2] / 1e3
        },
    }
}

fn to_ref(p: &Pose2) -> PosRot {
    PosRot::from_floats(p.x, p.y, p.yaw)
}

/// Times `f` once per pair and pass (per-call clock reads), then per chunk of [`CHUNK`] pairs.
fn time_each<F: FnMut(&(Pose2, Pose2))>(
    pairs: &[(Pose2, Pose2)],
    passes: usize,
    mut f: F,
) -> Stats {
    let mut ns = Vec::with_capacity(pairs.len() * passes);
    for _ in 0..passes {
        for pair in pairs {
            let t0 = Instant::now();
            f(pair);
            ns.push(t0.elapsed().as_nanos() as u64);
        }
    }
    let mut chunks = Vec::with_capacity(passes * pairs.len() / CHUNK + 1);
    for _ in 0..passes {
        for chunk in pairs.chunks_exact(CHUNK) {
            let t0 = Instant::now();
            for pair in chunk {
                f(pair);
            }
            chunks.push(t0.elapsed().as_nanos() as f64 / CHUNK as f64);
        }
    }
    stats(ns, chunks)
}

/// Runs the benchmark. Fails only on invalid limits or a plan refused by the planner.
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, PlanError> {
    let limits = cfg.limits;
    let mut planner = Planner::new(limits)?;
    let rho = 1.0 / limits.max_curvature;
    let pairs = random_pairs(cfg.pairs, cfg.radius_m, cfg.seed);
    let passes = cfg.passes.max(1);

    // Warm-up and plan statistics (this also grows the planner's sample buffer to its final size).
    let (mut arcs, mut dub, mut goals, mut samples) = (0usize, 0usize, 0usize, 0usize);
    for (s, g) in &pairs {
        let p = planner.plan(s, g)?;
        match p.path.kind {
            kino_path_planner::path::PathKind::Arc => arcs += 1,
            kino_path_planner::path::PathKind::Dubins(_) => dub += 1,
        }
        goals += p.goals.len();
        samples += planner.samples().len();
    }

    // Agreement of the two Dubins solvers on the same pairs.
    let mut agreement = Agreement {
        compared: 0,
        same_word: 0,
        max_segment_diff_m: 0.0,
    };
    for (s, g) in &pairs {
        let (Some(ours), Ok(theirs)) = (
            dubins::shortest(s, g, rho),
            RefPath::shortest_from(to_ref(s), to_ref(g), rho),
        ) else {
            continue;
        };
        agreement.compared += 1;
        if ours.word.as_str() == format!("{:?}", theirs.path_type) {
            agreement.same_word += 1;
            for i in 0..3 {
                let d = (ours.params[i] - theirs.param[i]).abs() * rho;
                agreement.max_segment_diff_m = agreement.max_segment_diff_m.max(d);
            }
        }
    }

    let full_plan = time_each(&pairs, passes, |(s, g)| {
        let _ = black_box(planner.plan(black_box(s), black_box(g)));
    });
    let dubins_ours = time_each(&pairs, passes, |(s, g)| {
        black_box(dubins::shortest(black_box(s), black_box(g), black_box(rho)));
    });
    let dubins_reference = time_each(&pairs, passes, |(s, g)| {
        let _ = black_box(RefPath::shortest_from(
            black_box(to_ref(s)),
            black_box(to_ref(g)),
            black_box(rho),
        ));
    });
    let step = limits.sample_step_m;
    let reference_path_and_samples = time_each(&pairs, passes, |(s, g)| {
        if let Ok(p) = RefPath::shortest_from(to_ref(s), to_ref(g), rho) {
            black_box(p.sample_many(step));
        }
    });

    let goal_us = 20.0;
    let n = pairs.len().max(1) as f64;
    let speedup_p50 = dubins_reference.p50_us / dubins_ours.p50_us.max(1e-9);
    let speedup_chunk = dubins_reference.chunk_median_us / dubins_ours.chunk_median_us.max(1e-9);
    Ok(BenchReport {
        bench: "path".to_string(),
        config: *cfg,
        meets_full_plan_goal: full_plan.p99_us <= goal_us,
        full_plan,
        dubins_ours,
        dubins_reference,
        reference_path_and_samples,
        arcs,
        dubins: dub,
        mean_goals: goals as f64 / n,
        mean_samples: samples as f64 / n,
        agreement,
        goal_full_plan_p99_us: goal_us,
        path_speedup_p50: speedup_p50,
        path_speedup_chunk_median: speedup_chunk,
        meets_path_goal: speedup_p50 >= 1.0 && speedup_chunk >= 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_goals_lie_within_the_radius() {
        for (s, g) in random_pairs(1000, 5.0, 7) {
            assert!(s.distance(&g) <= 5.0 + 1e-12);
        }
    }

    #[test]
    fn a_small_benchmark_reports_consistent_figures() {
        let r = run(&BenchConfig {
            pairs: 300,
            passes: 1,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(r.arcs + r.dubins, 300);
        assert_eq!(r.agreement.compared, 300);
        assert_eq!(r.agreement.same_word, 300);
        assert!(r.agreement.max_segment_diff_m < 1e-8);
        for s in [
            r.full_plan,
            r.dubins_ours,
            r.dubins_reference,
            r.reference_path_and_samples,
        ] {
            assert!(
                s.p50_us <= s.p99_us && s.p99_us <= s.max_us && s.p50_us > 0.0,
                "{s:?}"
            );
        }
        assert!(r.mean_goals >= 1.0 && r.mean_samples >= 2.0);
        assert!(r.full_plan.chunk_median_us > 0.0 && r.dubins_reference.chunk_median_us > 0.0);
        let json = serde_json::to_string(&r).unwrap();
        assert!(json.contains("\"full_plan\"") && json.contains("\"dubins_reference\""));
    }
}
