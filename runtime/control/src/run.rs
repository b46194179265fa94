//! The loop around the core: poll latest inputs, tick, publish by loaning, account statistics, sleep to the next
//! absolute deadline. No allocation, lock, blocking call or logging inside; a counting allocator proves it.

use std::sync::atomic::{AtomicBool, Ordering};

use ipc_schemas::{ControlStatus, Goal, JointCommand, ObjectState, RobotState, SafetyOverride};
use kino_bus::{Bus, BusError, Publisher, Subscriber};
use kino_rt::{alloc, now_ns, Histogram, PeriodicTimer};

use crate::core::ControlCore;

/// The loop's bus ports, opened once at start-up.
pub struct LoopIo {
    pub state: Subscriber<RobotState>,
    pub goal: Subscriber<Goal>,
    pub object: Subscriber<ObjectState>,
    pub safety: Subscriber<SafetyOverride>,
    pub command: Publisher<JointCommand>,
    pub status: Publisher<ControlStatus>,
}

impl LoopIo {
    /// Opens every port the loop needs; the bus refuses services whose overflow could block the loop.
    pub fn open(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self {
            state: bus.subscriber()?,
            goal: bus.subscriber()?,
            object: bus.subscriber()?,
            safety: bus.subscriber()?,
            command: bus.publisher()?,
            status: bus.publisher()?,
        })
    }
}

/// How the loop is paced.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoopOptions {
    /// Tick on each new robot state instead of the timer (the backend advances one step per command).
    pub lockstep: bool,
    /// Stop after this many ticks.
    pub max_ticks: Option<u64>,
    /// Whether start-up got every real-time setting it asked for (reported in the status).
    pub rt_ok: bool,
}

/// Preallocated loop statistics.
#[derive(Debug, Clone, Default)]
pub struct LoopStats {
    pub wake: Histogram,
    pub compute: Histogram,
    pub ticks: u64,
    pub overruns: u64,
    pub skipped: u64,
    pub publish_errors: u64,
    pub allocations: u64,
    pub voluntary_switches: u64,
    pub involuntary_switches: u64,
}

/// Final report of a run (printed as JSON by the process and read back by the benchmarks).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LoopReport {
    pub ticks: u64,
    pub overruns: u64,
    pub skipped_ticks: u64,
    pub wake_latency_us: Percentiles,
    pub compute_us: Percentiles,
    pub allocations_in_loop: u64,
    pub voluntary_switches_per_tick: f64,
    pub involuntary_switches: u64,
    pub safety_interventions: u64,
    pub publish_errors: u64,
    pub final_mode: std::borrow::Cow<'static, str>,
}

#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Percentiles {
    pub p50: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

impl Percentiles {
    pub fn of(h: &Histogram) -> Self {
        Self {
            p50: h.percentile(50.0),
            p99: h.percentile(99.0),
            p999: h.percentile(99.9),
            max: h.max_us(),
        }
    }
}

impl LoopStats {
    pub fn report(&self, core: &ControlCore) -> LoopReport {
        LoopReport {
            ticks: self.ticks,
            overruns: self.overruns,
            skipped_ticks: self.skipped,
            wake_latency_us: Percentiles::of(&self.wake),
            compute_us: Percentiles::of(&self.compute),
            allocations_in_loop: self.allocations,
            voluntary_switches_per_tick: if self.ticks == 0 {
                0.0
            } else {
                self.voluntary_switches as f64 / self.ticks as f64
            },
            involuntary_switches: self.involuntary_switches,
            safety_interventions: core.interventions(),
            publish_errors: self.publish_errors,
            final_mode: core.mode().name().into(),
        }
    }
}

/// Waits, without a timer, for a robot state newer than `last_seq` (lockstep), at most `timeout_ns`.
fn wait_for_new_state(io: &mut LoopIo, last_seq: u64, timeout_ns: u64, stop: &AtomicBool) {
    let t0 = now_ns();
    let mut spins = 0u32;
    loop {
        io.state.poll();
        if io
            .state
            .latest()
            .map(|s| s.header.seq > last_seq)
            .unwrap_or(false)
        {
            return;
        }
        if stop.load(Ordering::Relaxed) || now_ns() - t0 > timeout_ns {
            return;
        }
        spins += 1;
        if spins < 64 {
            std::hint::spin_loop();
        } else {
            // The backend is a separate process on a 2-core machine: give it the CPU.
            std::thread::sleep(std::time::Duration::from_micros(20));
        }
    }
}

/// Runs the loop until `stop` is set or `opts.max_ticks` is reached. Call it on the thread that was given the
/// real-time settings. Counting of allocations and context switches covers exactly this call.
pub fn run_loop(
    core: &mut ControlCore,
    io: &mut LoopIo,
    stats: &mut LoopStats,
    opts: &LoopOptions,
    stop: &AtomicBool,
) {
    let mut status = ControlStatus::default();
    let status_every = core.status_every();
    let stale_ns = core.resolved().state_stale_ns;
    let mut timer = PeriodicTimer::new(core.period_ns());
    let (v0, iv0) = kino_rt::thread_context_switches();
    let a0 = alloc::armed_allocations();
    alloc::arm();
    let mut last_state_seq = 0u64;
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if let Some(max) = opts.max_ticks {
            if stats.ticks >= max {
                break;
            }
        }
        let t_wake;
        if opts.lockstep {
            wait_for_new_state(io, last_state_seq, stale_ns, stop);
            t_wake = now_ns();
            stats.wake.record_ns(0);
        } else {
            let w = timer.wait();
            t_wake = now_ns();
            stats.wake.record_ns(w.latency_ns);
            stats.skipped += w.skipped;
        }

        io.state.poll();
        io.goal.poll();
        io.object.poll();
        io.safety.poll();
        let state = io.state.latest().copied();
        if let Some(s) = state.as_ref() {
            last_state_seq = s.header.seq;
        }
        let cmd = *core.tick(
            t_wake,
            state.as_ref(),
            io.goal.latest(),
            io.object.latest(),
            io.safety.latest(),
        );
        if io.command.publish(&cmd).is_err() {
            stats.publish_errors += 1;
        }
        stats.ticks += 1;

        if stats.ticks.is_multiple_of(status_every) {
            core.fill_status(state.as_ref(), io.object.latest(), &mut status);
            status.ticks = stats.ticks;
            status.overruns = timer.overruns();
            status.skipped_ticks = stats.skipped;
            status.loop_allocations = alloc::armed_allocations() - a0;
            status.rt_ok = opts.rt_ok as u8;
            status.wake_p50_us = stats.wake.percentile(50.0) as f32;
            status.wake_p99_us = stats.wake.percentile(99.0) as f32;
            status.wake_max_us = stats.wake.max_us() as f32;
            status.compute_p50_us = stats.compute.percentile(50.0) as f32;
            status.compute_p99_us = stats.compute.percentile(99.0) as f32;
            status.compute_max_us = stats.compute.max_us() as f32;
            if io.status.publish(&status).is_err() {
                stats.publish_errors += 1;
            }
        }
        let t_end = now_ns();
        stats.compute.record_ns(t_end - t_wake);
        if !opts.lockstep {
            timer.note_work_end(t_end);
        }
    }
    alloc::disarm();
    stats.overruns = timer.overruns();
    stats.allocations = alloc::armed_allocations() - a0;
    let (v1, iv1) = kino_rt::thread_context_switches();
    stats.voluntary_switches = v1 - v0;
    stats.involuntary_switches = iv1 - iv0;
}
