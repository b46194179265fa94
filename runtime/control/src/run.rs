//! The loop around the core: poll latest inputs, tick, publish by loaning, account statistics, sleep to the next
//! absolute deadline. No allocation, lock, blocking call or logging inside; a counting allocator proves it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ipc_schemas::{ControlStatus, Goal, JointCommand, ObjectState, RobotState, SafetyOverride};
use kino_bus::{Bus, BusError, Publisher, Subscriber};
use kino_rt::{alloc, now_ns, Histogram, PeriodicTimer};

use crate::core::ControlCore;

/// Goals reach the loop through a relay thread of the control process: goals travel on a queue (a killed and
/// restarted executive must be able to publish again, see `kino_bus::Qos::GOALS`), and a queue subscriber
/// allocates when a new publisher connects — on its own thread, never on the loop's. The relay forwards every goal
/// into a lock-free ring; the loop drains it each tick without allocating and keeps the latest.
pub struct GoalInbox {
    rx: rtrb::Consumer<Goal>,
    latest: Option<Goal>,
    stop: Arc<AtomicBool>,
    relay: Option<std::thread::JoinHandle<()>>,
}

impl GoalInbox {
    /// Starts the relay on its own bus node under `root` (a normal-priority thread; start it before the loop
    /// thread takes its real-time settings so that it does not inherit them).
    pub fn start(root: &str) -> Result<Self, BusError> {
        let (mut tx, rx) = rtrb::RingBuffer::new(64);
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let relay = {
            let (root, stop) = (root.to_string(), stop.clone());
            std::thread::Builder::new()
                .name("control-goals".into())
                .spawn(move || {
                    let opened = Bus::new(&root, "control-goals", ipc_schemas::source::CONTROL)
                        .and_then(|bus| bus.subscriber::<Goal>().map(|s| (bus, s)));
                    let (_bus, mut sub) = match opened {
                        Ok(v) => {
                            let _ = ready_tx.send(Ok(()));
                            v
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    while !stop.load(Ordering::Relaxed) {
                        while let Ok(Some(g)) = sub.next() {
                            // The loop drains the ring every tick: it is never full while the loop runs.
                            let _ = tx.push(g);
                        }
                        std::thread::sleep(Duration::from_millis(1));
                    }
                })
                .map_err(|e| BusError::Port {
                    service: "goal relay".into(),
                    detail: e.to_string(),
                })?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => {
                return Err(BusError::Port {
                    service: "goal relay".into(),
                    detail: "the relay thread ended before it opened the goal topic".into(),
                })
            }
        }
        Ok(Self {
            rx,
            latest: None,
            stop,
            relay: Some(relay),
        })
    }

    /// Takes the goals relayed since the last call (allocation-free); true when there was a new one.
    pub fn poll(&mut self) -> bool {
        let mut new = false;
        while let Ok(g) = self.rx.pop() {
            self.latest = Some(g);
            new = true;
        }
        new
    }

    pub fn latest(&self) -> Option<&Goal> {
        self.latest.as_ref()
    }
}

impl Drop for GoalInbox {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.relay.take() {
            let _ = t.join();
        }
    }
}

/// The loop's bus ports, opened once at start-up.
pub struct LoopIo {
    pub state: Subscriber<RobotState>,
    pub goal: GoalInbox,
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
            goal: GoalInbox::start(bus.root())?,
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
    /// Grasps the whole-body controller gave up because the object left the hands without a release.
    #[serde(default)]
    pub grasps_lost: u32,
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
            grasps_lost: core.grasps_lost(),
            publish_errors: self.publish_errors,
            final_mode: core.mode().name().into(),
        }
    }
}

/// Lockstep: how long the loop waits for the backend's next state before it ticks with the old one (which the core
/// then finds stale → damping). Robot time stands still while the backend is late, so only a backend that is gone
/// should make the loop act; with the wall-clock stale limit (20 ms) a host stall of the backend's vCPU (20–110 ms
/// on this VM) sent the physics one-tick damping commands about 15 times in a box task (`kino eval`, trial 6).
pub const LOCKSTEP_STATE_WAIT_NS: u64 = 500_000_000;

/// Waits, without a timer, for a robot state newer than `last_seq` (lockstep), at most `timeout_ns`; whether one
/// came.
fn wait_for_new_state(io: &mut LoopIo, last_seq: u64, timeout_ns: u64, stop: &AtomicBool) -> bool {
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
            return true;
        }
        if stop.load(Ordering::Relaxed) || now_ns() - t0 > timeout_ns {
            return false;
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
        // The time the core judges the state's age by: the wall clock, except for a new state in lockstep, which
        // is fresh by construction (the backend waits for this tick's command).
        let mut t_judge = None;
        if opts.lockstep {
            let new_state = wait_for_new_state(io, last_state_seq, LOCKSTEP_STATE_WAIT_NS, stop);
            t_wake = now_ns();
            // Only a backend that says it is in lockstep waits for the command; any other is judged by the clock.
            if new_state {
                t_judge = io
                    .state
                    .latest()
                    .filter(|s| s.flags & ipc_schemas::state_flags::LOCKSTEP != 0)
                    .map(|s| s.header.stamp_ns.min(t_wake));
            }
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
            t_judge.unwrap_or(t_wake),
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
