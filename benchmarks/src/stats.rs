//! The one percentile helper of the benchmarks, over raw samples. The loop's own figures come from
//! `kino_rt::Histogram` (1 µs buckets); the benchmarks time sub-microsecond operations as well, so they sort the
//! samples instead.

use serde::Serialize;

/// The value at quantile `q` (0..=1) of sorted samples: the nearest rank of `q · (n − 1)`; 0 for no samples.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The median of per-round figures (the upper one of an even count); 0 for none. Benchmarks that compare a phase
/// with its baseline run interleaved rounds and report this: on a host that stalls vCPUs for tens of
/// milliseconds one round's ratio can read 2.7 and the next 1.06.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// p50 / p99 / max of a set of samples (in the samples' unit).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Spread {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Spread {
    /// Sorts the samples in place and reads the spread.
    pub fn of(samples: &mut [f64]) -> Self {
        samples.sort_by(f64::total_cmp);
        Self {
            p50: quantile(samples, 0.5),
            p99: quantile(samples, 0.99),
            max: samples.last().copied().unwrap_or(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_nearest_ranks_and_empty_sets_give_zero() {
        let mut v: Vec<f64> = (1..=101).rev().map(f64::from).collect();
        let s = Spread::of(&mut v);
        assert_eq!((s.p50, s.p99, s.max), (51.0, 100.0, 101.0));
        assert_eq!(quantile(&[], 0.5), 0.0);
        assert_eq!(Spread::of(&mut []), Spread::default());
        assert_eq!(quantile(&[3.0], 0.99), 3.0);
    }
}
