//! Run modes of the sim process. Real time: physics steps are paced to the wall clock with absolute deadlines
//! (the control loop drives the plant exactly as it would the robot). Lockstep: one physics step per command
//! tick, no pacing — deterministic and as fast as the CPU allows.
use std::time::{Duration, Instant};

/// How the sim advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    RealTime,
    Lockstep,
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "realtime" | "real-time" | "rt" => Ok(Mode::RealTime),
            "lockstep" => Ok(Mode::Lockstep),
            _ => Err(format!("unknown sim mode `{s}` (realtime | lockstep)")),
        }
    }
}

/// Absolute-deadline pacer: [`wait`](Pacer::wait) returns at start + k·period. A step that ends after its
/// deadline does not make later steps burst to catch up: the missed periods are skipped and counted, as the
/// control loop does.
#[derive(Debug)]
pub struct Pacer {
    period: Duration,
    next: Instant,
    skipped: u64,
}

impl Pacer {
    pub fn new(period: Duration) -> Self {
        Pacer {
            period,
            next: Instant::now() + period,
            skipped: 0,
        }
    }

    /// Sleep until the next deadline.
    pub fn wait(&mut self) {
        let now = Instant::now();
        if now < self.next {
            std::thread::sleep(self.next - now);
            self.next += self.period;
            return;
        }
        // Late: skip the periods already past (no catch-up burst).
        let behind = (now - self.next).as_nanos() / self.period.as_nanos().max(1);
        self.skipped += behind as u64;
        self.next += self.period * (behind as u32 + 1);
    }

    /// Periods dropped when a step overran (not replayed).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// The deadline the next [`wait`](Pacer::wait) sleeps to.
    pub fn next_deadline(&self) -> Instant {
        self.next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_holds_the_wall_clock_rate() {
        let period = Duration::from_millis(2);
        let t0 = Instant::now();
        let mut p = Pacer::new(period);
        for _ in 0..50 {
            p.wait();
        }
        let el = t0.elapsed();
        // 50 waits of 2 ms, each returning no earlier than its deadline: never faster than the clock, whatever the
        // host's stalls (each stall skips periods, which only moves the deadlines later).
        assert!(el >= period * 50, "{el:?}");
        // Not slower either, beyond the skipped periods and a margin for one stall of the last wake-up.
        let bound = period * (50 + p.skipped() as u32) + Duration::from_millis(500);
        assert!(el < bound, "{el:?} (skipped {})", p.skipped());
    }

    #[test]
    fn an_overrun_skips_periods_instead_of_bursting() {
        let period = Duration::from_millis(2);
        let mut p = Pacer::new(period);
        let grid = p.next_deadline();
        std::thread::sleep(Duration::from_millis(11));
        let before = Instant::now();
        p.wait();
        assert!(p.skipped() >= 4, "skipped {}", p.skipped());
        // The late wait returned at once and moved the next deadline to the first one on the grid still ahead of it:
        // the next wait sleeps rather than returning at once in a burst.
        let next = p.next_deadline();
        assert!(next > before, "the next deadline is in the past");
        let k = (next - grid).as_nanos() / period.as_nanos();
        assert_eq!(grid + period * k as u32, next, "off the grid");
        assert_eq!(k as u64, p.skipped() + 1);
    }

    #[test]
    fn modes_parse_from_their_names() {
        assert_eq!("lockstep".parse::<Mode>().unwrap(), Mode::Lockstep);
        assert_eq!("realtime".parse::<Mode>().unwrap(), Mode::RealTime);
        assert!("fast".parse::<Mode>().is_err());
    }
}
