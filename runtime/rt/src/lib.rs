//! Real-time facilities for the control process: CPU affinity, SCHED_FIFO, mlockall, stack prefaulting, an
//! absolute-deadline periodic timer, preallocated latency histograms, per-thread context-switch counts and a
//! counting global allocator that proves the loop allocates nothing; and the host's real-time readiness check
//! (`kino rt check`: [`check`], with the wake-up latency measurement of [`wake`]).
//!
//! Everything here is Linux-specific (the G1's onboard computer and the development machines run Linux).

pub mod alloc;
pub mod check;
#[cfg(feature = "fuzz")]
pub mod fuzz;
pub mod histogram;
pub mod paths;
pub mod signals;
pub mod timer;
pub mod wake;

pub use alloc::CountingAlloc;
pub use histogram::Histogram;
pub use paths::shared_dir;
pub use timer::{now_ns, PeriodicTimer, Wake};

/// What the process asked of the OS at start-up.
#[derive(Debug, Clone, Default, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// CPU to pin the calling thread to (None: leave the affinity alone).
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority 1..=99 (None: stay SCHED_OTHER).
    pub fifo_priority: Option<i32>,
    /// Lock all current and future pages in RAM.
    pub mlockall: bool,
    /// Bytes of stack to touch so the loop never page-faults on it.
    pub prefault_stack_bytes: usize,
}

/// The outcome of each request; a refused request is reported and the process continues, flagged.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct RtReport {
    pub affinity: Outcome,
    pub fifo: Outcome,
    pub mlockall: Outcome,
    pub prefault_stack_bytes: usize,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Not requested.
    #[default]
    Skipped,
    Granted,
    /// Refused by the OS, with the reason.
    Refused(String),
}

impl Outcome {
    pub fn is_ok(&self) -> bool {
        !matches!(self, Outcome::Refused(_))
    }
}

impl RtReport {
    /// True when nothing requested was refused.
    pub fn all_granted(&self) -> bool {
        self.affinity.is_ok() && self.fifo.is_ok() && self.mlockall.is_ok()
    }

    /// One line per request, for the operator.
    pub fn describe(&self) -> String {
        let f = |name: &str, o: &Outcome| match o {
            Outcome::Skipped => format!("{name}: not requested"),
            Outcome::Granted => format!("{name}: granted"),
            Outcome::Refused(why) => format!("{name}: REFUSED ({why}); continuing without it"),
        };
        format!(
            "{}; {}; {}; stack prefaulted: {} KiB",
            f("cpu affinity", &self.affinity),
            f("SCHED_FIFO", &self.fifo),
            f("mlockall", &self.mlockall),
            self.prefault_stack_bytes / 1024
        )
    }
}

fn errno_string() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Pins the calling thread to `cpu`.
pub fn set_affinity(cpu: usize) -> Outcome {
    let ncpu = num_cpus();
    if cpu >= ncpu {
        return Outcome::Refused(format!(
            "cpu {cpu} does not exist (this machine has {ncpu})"
        ));
    }
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write inside it; sched_setaffinity reads it.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Outcome::Granted
    } else {
        Outcome::Refused(errno_string())
    }
}

/// Pins the calling thread to a set of CPUs (for non-real-time threads: "the other cores").
pub fn set_affinity_set(cpus: &[usize]) -> Outcome {
    // SAFETY: as in set_affinity.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Outcome::Granted
    } else {
        Outcome::Refused(errno_string())
    }
}

/// Number of online CPUs.
pub fn num_cpus() -> usize {
    // SAFETY: sysconf has no memory-safety preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n < 1 {
        1
    } else {
        n as usize
    }
}

/// Switches the calling thread to SCHED_FIFO at `priority`.
pub fn set_fifo(priority: i32) -> Outcome {
    if !(1..=99).contains(&priority) {
        return Outcome::Refused(format!("priority {priority} is outside 1..=99"));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self is always valid; param is a valid sched_param.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Outcome::Granted
    } else {
        Outcome::Refused(format!(
            "{} (needs CAP_SYS_NICE or an rtprio limit, e.g. LimitRTPRIO= in the systemd unit)",
            std::io::Error::from_raw_os_error(rc)
        ))
    }
}

/// Locks all current and future pages.
pub fn lock_memory() -> Outcome {
    // SAFETY: mlockall has no memory-safety preconditions.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Outcome::Granted
    } else {
        Outcome::Refused(format!(
            "{} (raise LimitMEMLOCK / ulimit -l)",
            errno_string()
        ))
    }
}

/// Touches `bytes` of stack below the current frame so later use does not page-fault.
#[inline(never)]
pub fn prefault_stack(bytes: usize) -> usize {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) -> usize {
        let mut buf = [0u8; CHUNK];
        // black_box keeps the compiler from eliding the writes.
        std::hint::black_box(&mut buf);
        for i in (0..CHUNK).step_by(4096) {
            // SAFETY: i < CHUNK; volatile write to our own stack array.
            unsafe { core::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
        }
        std::hint::black_box(&buf);
        if remaining > CHUNK {
            CHUNK + touch(remaining - CHUNK)
        } else {
            CHUNK
        }
    }
    if bytes == 0 {
        0
    } else {
        touch(bytes)
    }
}

/// Applies `cfg` to the calling thread/process, reporting each outcome.
pub fn apply(cfg: &RtConfig) -> RtReport {
    let affinity = cfg.cpu.map(set_affinity).unwrap_or_default();
    let mlockall = if cfg.mlockall {
        lock_memory()
    } else {
        Outcome::Skipped
    };
    let prefault_stack_bytes = prefault_stack(cfg.prefault_stack_bytes);
    let fifo = cfg.fifo_priority.map(set_fifo).unwrap_or_default();
    RtReport {
        affinity,
        fifo,
        mlockall,
        prefault_stack_bytes,
    }
}

/// Voluntary and involuntary context switches of the calling thread so far (getrusage RUSAGE_THREAD).
pub fn thread_context_switches() -> (u64, u64) {
    // SAFETY: rusage is plain data written by getrusage.
    unsafe {
        let mut ru: libc::rusage = core::mem::zeroed();
        libc::getrusage(libc::RUSAGE_THREAD, &mut ru);
        (ru.ru_nvcsw as u64, ru.ru_nivcsw as u64)
    }
}

/// CPU time (user + system) of the calling process, ns.
pub fn process_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sets the calling thread's nice value (for low-priority service threads).
pub fn set_nice(nice: i32) -> Outcome {
    // SAFETY: setpriority has no memory-safety preconditions; who = 0 is the calling thread on Linux.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, nice) };
    if rc == 0 {
        Outcome::Granted
    } else {
        Outcome::Refused(errno_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_out_of_range_fifo_priority_is_refused_with_the_reason() {
        match set_fifo(120) {
            Outcome::Refused(why) => assert!(why.contains("1..=99")),
            other => panic!("expected refusal, got {other:?}"),
        }
    }

    #[test]
    fn pinning_to_a_cpu_that_does_not_exist_is_refused() {
        assert!(matches!(set_affinity(10_000), Outcome::Refused(_)));
    }

    #[test]
    fn prefaulting_touches_at_least_the_requested_stack() {
        assert!(prefault_stack(100 * 1024) >= 100 * 1024);
        assert_eq!(prefault_stack(0), 0);
    }

    #[test]
    fn context_switch_counters_only_grow_when_the_thread_sleeps() {
        let (v0, _) = thread_context_switches();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let (v1, _) = thread_context_switches();
        assert!(v1 > v0);
    }
}
