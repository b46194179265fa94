//! Preallocated latency histogram: fixed log-linear buckets (1 µs resolution below 1 ms, then 64 sub-buckets per
//! power of two up to ~67 s), so recording is a few integer operations and never allocates.

const LINEAR_US: u64 = 1024; // 1 µs buckets for [0, 1024) µs
const SUB: u64 = 64; // sub-buckets per octave above that
const OCTAVES: u64 = 16; // 2^10 .. 2^26 µs
const BUCKETS: usize = (LINEAR_US + SUB * OCTAVES) as usize;

/// A histogram of durations in microseconds.
#[derive(Clone)]
pub struct Histogram {
    counts: [u64; BUCKETS],
    total: u64,
    max_us: u64,
    sum_us: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl core::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "Histogram(n={}, p50={}us, p99={}us, max={}us)",
            self.total,
            self.percentile(50.0),
            self.percentile(99.0),
            self.max_us
        )
    }
}

fn bucket_of(us: u64) -> usize {
    if us < LINEAR_US {
        return us as usize;
    }
    let octave = 63 - us.leading_zeros() as u64; // >= 10
    let o = octave - 10;
    if o >= OCTAVES {
        return BUCKETS - 1;
    }
    let base = 1u64 << octave;
    let sub = (us - base) * SUB / base;
    (LINEAR_US + o * SUB + sub) as usize
}

fn bucket_upper(b: usize) -> u64 {
    let b = b as u64;
    if b < LINEAR_US {
        return b;
    }
    let o = (b - LINEAR_US) / SUB;
    let sub = (b - LINEAR_US) % SUB;
    let base = 1u64 << (o + 10);
    base + (sub + 1) * base / SUB - 1
}

impl Histogram {
    pub const fn new() -> Self {
        Self {
            counts: [0; BUCKETS],
            total: 0,
            max_us: 0,
            sum_us: 0,
        }
    }

    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        self.record_us(ns / 1000);
    }

    #[inline]
    pub fn record_us(&mut self, us: u64) {
        self.counts[bucket_of(us)] += 1;
        self.total += 1;
        self.sum_us += us;
        if us > self.max_us {
            self.max_us = us;
        }
    }

    pub fn count(&self) -> u64 {
        self.total
    }

    pub fn max_us(&self) -> u64 {
        self.max_us
    }

    pub fn mean_us(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            self.sum_us as f64 / self.total as f64
        }
    }

    /// The value at percentile `p` (0..=100), as the upper edge of its bucket (exact below 1 ms), capped at max.
    pub fn percentile(&self, p: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((p / 100.0) * self.total as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bucket_upper(b).min(self.max_us);
            }
        }
        self.max_us
    }

    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Adds another histogram's counts.
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.total += other.total;
        self.sum_us += other.sum_us;
        self.max_us = self.max_us.max(other.max_us);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_exact_below_one_millisecond() {
        let mut h = Histogram::new();
        for us in 1..=100 {
            h.record_us(us);
        }
        assert_eq!(h.percentile(50.0), 50);
        assert_eq!(h.percentile(99.0), 99);
        assert_eq!(h.percentile(100.0), 100);
        assert_eq!(h.max_us(), 100);
    }

    #[test]
    fn large_values_land_within_two_percent_of_their_bucket_edge() {
        for us in [1500u64, 20_000, 150_000, 3_000_000] {
            let mut h = Histogram::new();
            h.record_us(us);
            h.record_us(us + 1);
            let p = h.percentile(50.0);
            assert!(p >= us && (p as f64) <= us as f64 * 1.02, "{us} -> {p}");
        }
    }

    #[test]
    fn bucket_edges_are_monotonic() {
        let mut last = 0;
        for b in 1..BUCKETS {
            let u = bucket_upper(b);
            assert!(u > last, "bucket {b}");
            assert_eq!(bucket_of(u), b);
            last = u;
        }
    }
}
