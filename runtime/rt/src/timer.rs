//! Absolute-deadline periodic timer on CLOCK_MONOTONIC: `clock_nanosleep(TIMER_ABSTIME)`, so jitter never
//! accumulates; an overrun skips the missed ticks and counts them instead of bursting to catch up.

/// CLOCK_MONOTONIC now, ns: the clock that stamps every message header (one implementation, the vocabulary's).
pub use ipc_schemas::monotonic_ns as now_ns;

/// What one wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Wake {
    /// The deadline this wake-up served, ns.
    pub deadline_ns: u64,
    /// How late the thread woke after the deadline, ns.
    pub latency_ns: u64,
    /// Whole periods that passed without a tick (skipped, not replayed).
    pub skipped: u64,
}

/// A periodic timer with absolute deadlines.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    period_ns: u64,
    next_ns: u64,
    ticks: u64,
    skipped: u64,
    overruns: u64,
}

impl PeriodicTimer {
    /// First deadline one period from now.
    pub fn new(period_ns: u64) -> Self {
        assert!(period_ns > 0, "period must be positive");
        Self {
            period_ns,
            next_ns: now_ns() + period_ns,
            ticks: 0,
            skipped: 0,
            overruns: 0,
        }
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Sleeps until the next deadline. When the caller is already past it (an overrun), the missed periods are
    /// skipped: the next deadline becomes the first one still in the future, and the skipped count grows.
    pub fn wait(&mut self) -> Wake {
        let deadline = self.next_ns;
        let ts = libc::timespec {
            tv_sec: (deadline / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: ts is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    core::ptr::null_mut(),
                )
            };
            if rc != libc::EINTR {
                break;
            }
        }
        let now = now_ns();
        let latency_ns = now.saturating_sub(deadline);
        self.ticks += 1;
        let mut skipped = 0;
        self.next_ns = deadline + self.period_ns;
        if now >= self.next_ns {
            // Late by at least one whole period: do not burst, skip to the next future deadline.
            skipped = (now - deadline) / self.period_ns;
            self.next_ns = deadline + (skipped + 1) * self.period_ns;
            self.skipped += skipped;
            self.overruns += 1;
        }
        Wake {
            deadline_ns: deadline,
            latency_ns,
            skipped,
        }
    }

    /// Records that the work of the current tick ended at `end_ns`: work that ran past the next deadline is an
    /// overrun even when the sleep itself was on time.
    pub fn note_work_end(&mut self, end_ns: u64) -> bool {
        if end_ns > self.next_ns {
            self.overruns += 1;
            true
        } else {
            false
        }
    }

    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    pub fn overruns(&self) -> u64 {
        self.overruns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadlines_advance_by_whole_periods_one_plus_the_skipped_ones() {
        // On time, one period; a wake-up late by whole periods (this VM stalls vCPUs for milliseconds: CI saw 3 ms)
        // skips them and says how many. The skip moves the *next* deadline, so the step from a to b is
        // 1 + a.skipped periods — the deadline grid never shifts.
        let mut t = PeriodicTimer::new(1_000_000);
        let mut a = t.wait();
        let mut skipped = a.skipped;
        for i in 0..200 {
            if i % 50 == 25 {
                // A stall of our own, so the skip path runs on every run, not only when the host stalls.
                std::thread::sleep(std::time::Duration::from_micros(3_500));
            }
            let b = t.wait();
            assert_eq!(b.deadline_ns - a.deadline_ns, (1 + a.skipped) * 1_000_000);
            skipped += b.skipped;
            a = b;
        }
        assert!(
            skipped >= 8,
            "four 3.5 ms stalls skip at least 2 periods each, saw {skipped}"
        );
        assert_eq!(t.skipped(), skipped);
    }

    #[test]
    fn an_overrun_skips_missed_ticks_instead_of_bursting() {
        let mut t = PeriodicTimer::new(1_000_000);
        t.wait();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let w = t.wait();
        // The wait after a 5 ms stall returns at once, reports the skipped periods, and the next deadline is the
        // first one on the grid after that wake-up (no burst of back-to-back ticks).
        assert!(w.skipped >= 3, "skipped {}", w.skipped);
        assert!(t.overruns() >= 1);
        let w2 = t.wait();
        assert_eq!(w2.deadline_ns, w.deadline_ns + (1 + w.skipped) * 1_000_000);
        assert!(
            w2.deadline_ns > w.deadline_ns + w.latency_ns,
            "the next deadline must be after the late wake-up"
        );
    }
}
