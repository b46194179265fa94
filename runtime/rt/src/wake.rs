//! Cyclictest-style wake-up latency on one CPU: a thread pinned to it (SCHED_FIFO when permitted) sleeps to
//! absolute deadlines with the loop's own [`PeriodicTimer`] at each rate in turn; latency = wake time − deadline,
//! into a [`Histogram`]. The same path the control loop sleeps on, so the figures are the loop's wake-up latency.

use crate::{set_affinity, set_fifo, Histogram, Outcome, PeriodicTimer};
use serde::Serialize;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct WakeConfig {
    pub cpu: usize,
    /// Rates, one after the other.
    pub rates_hz: Vec<u32>,
    /// Seconds at each rate.
    pub seconds_per_rate: f64,
    /// SCHED_FIFO priority asked for (the control unit's is 80).
    pub fifo_priority: i32,
}

/// Percentiles of a latency histogram, µs (1 µs resolution below 1 ms).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

impl LatencySummary {
    pub fn of(h: &Histogram) -> Self {
        LatencySummary {
            p50: h.percentile(50.0),
            p99: h.percentile(99.0),
            p999: h.percentile(99.9),
            max: h.max_us(),
        }
    }
}

/// One rate's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateLatency {
    pub rate_hz: u32,
    pub samples: u64,
    /// Whole periods missed (the thread woke more than a period late).
    pub skipped: u64,
    pub mean_us: f64,
    #[serde(flatten)]
    pub latency_us: LatencySummary,
}

/// The measurement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WakeReport {
    pub cpu: usize,
    pub affinity: Outcome,
    /// SCHED_FIFO at the priority asked for, or refused (the measurement then ran under SCHED_OTHER).
    pub fifo: Outcome,
    pub fifo_priority: i32,
    pub per_rate: Vec<RateLatency>,
    /// All rates together.
    pub overall_us: LatencySummary,
}

/// Runs the measurement on a new thread (the caller's affinity and policy stay as they are).
pub fn measure_wake_latency(cfg: &WakeConfig) -> WakeReport {
    let cfg = cfg.clone();
    std::thread::Builder::new()
        .name("kino-wake".into())
        .spawn(move || measure_on_this_thread(&cfg))
        .expect("spawning the measurement thread")
        .join()
        .expect("the measurement thread does not panic")
}

fn measure_on_this_thread(cfg: &WakeConfig) -> WakeReport {
    let affinity = set_affinity(cfg.cpu);
    let fifo = set_fifo(cfg.fifo_priority);
    crate::prefault_stack(64 * 1024);
    let mut overall = Box::new(Histogram::new());
    let mut h = Box::new(Histogram::new());
    let mut per_rate = Vec::with_capacity(cfg.rates_hz.len());
    for &rate in &cfg.rates_hz {
        let period_ns = 1_000_000_000 / u64::from(rate.max(1));
        let n = (cfg.seconds_per_rate.max(0.0) * f64::from(rate)).round() as u64;
        h.reset();
        let mut t = PeriodicTimer::new(period_ns);
        for _ in 0..n {
            let w = t.wait();
            h.record_ns(w.latency_ns);
        }
        overall.merge(&h);
        per_rate.push(RateLatency {
            rate_hz: rate,
            samples: h.count(),
            skipped: t.skipped(),
            mean_us: h.mean_us(),
            latency_us: LatencySummary::of(&h),
        });
    }
    WakeReport {
        cpu: cfg.cpu,
        affinity,
        fifo,
        fifo_priority: cfg.fifo_priority,
        per_rate,
        overall_us: LatencySummary::of(&overall),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_period_at_each_rate_is_one_sample_and_latencies_are_ordered() {
        let r = measure_wake_latency(&WakeConfig {
            cpu: 0,
            rates_hz: vec![500, 1000],
            seconds_per_rate: 0.1,
            fifo_priority: 80,
        });
        assert_eq!(r.affinity, Outcome::Granted);
        assert_eq!(
            r.per_rate.iter().map(|p| p.samples).collect::<Vec<_>>(),
            [50, 100]
        );
        for s in r
            .per_rate
            .iter()
            .map(|p| p.latency_us)
            .chain([r.overall_us])
        {
            assert!(
                s.p50 <= s.p99 && s.p99 <= s.p999 && s.p999 <= s.max,
                "{s:?}"
            );
        }
        let max = r.per_rate.iter().map(|p| p.latency_us.max).max().unwrap();
        assert_eq!(r.overall_us.max, max);
    }
}
