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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_holds_the_wall_clock_rate() {
        let mut p = Pacer::new(Duration::from_millis(2));
        let t0 = Instant::now();
        for _ in 0..50 {
            p.wait();
        }
        let el = t0.elapsed();
        // 50 periods of 2 ms: never faster than the clock; slack for a loaded CI machine above.
        assert!(el >= Duration::from_millis(100), "{el:?}");
        assert!(el < Duration::from_millis(400), "{el:?}");
    }

    #[test]
    fn an_overrun_skips_periods_instead_of_bursting() {
        let mut p = Pacer::new(Duration::from_millis(2));
        std::thread::sleep(Duration::from_millis(11));
        p.wait();
        assert!(p.skipped() >= 4, "skipped {}", p.skipped());
        let t = Instant::now();
        p.wait();
        // The next wait sleeps (to the next aligned deadline) rather than returning at once.
        assert!(t.elapsed() > Duration::from_micros(100));
    }

    #[test]
    fn modes_parse_from_their_names() {
        assert_eq!("lockstep".parse::<Mode>().unwrap(), Mode::Lockstep);
        assert_eq!("realtime".parse::<Mode>().unwrap(), Mode::RealTime);
        assert!("fast".parse::<Mode>().is_err());
    }
}
