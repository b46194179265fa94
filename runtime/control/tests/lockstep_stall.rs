//! Lockstep: robot time waits for control, so a backend that is late (a host stall of its CPU) is no stale state —
//! the loop keeps its mode through it; a backend that stops for good still gets damping.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ipc_schemas::{source, ControlMode, Goal, JointCommand, ObjectState, RobotState};
use kino_control::run::{LoopOptions, LoopStats};
use kino_control::{ControlConfig, ControlCore, LoopIo};
use kino_sim::plant::{KinematicPlant, PlantConfig};
use kino_sim::process::{run_backend, Backend, BackendIo, RunOptions};

/// The kinematic plant, which sleeps `stall` before publishing the state of step `at`, and stops stepping at `end`.
struct Stalling {
    plant: KinematicPlant,
    steps: Arc<AtomicU64>,
    at: u64,
    stall: Duration,
}

impl Backend for Stalling {
    fn dt(&self) -> f64 {
        Backend::dt(&self.plant)
    }
    fn write_state(&mut self, s: &mut RobotState, lockstep: bool) {
        if self.steps.load(Ordering::Relaxed) == self.at {
            std::thread::sleep(self.stall);
        }
        Backend::write_state(&mut self.plant, s, lockstep)
    }
    fn write_object(&mut self, o: &mut ObjectState) -> bool {
        Backend::write_object(&mut self.plant, o)
    }
    fn set_goal(&mut self, goal: &Goal) {
        Backend::set_goal(&mut self.plant, goal)
    }
    fn set_override_damping(&mut self, on: bool) {
        Backend::set_override_damping(&mut self.plant, on)
    }
    fn apply_command(&mut self, cmd: &JointCommand) {
        Backend::apply_command(&mut self.plant, cmd)
    }
    fn step(&mut self) {
        self.steps.fetch_add(1, Ordering::Relaxed);
        Backend::step(&mut self.plant)
    }
    fn backend_damping(&self) -> bool {
        Backend::backend_damping(&self.plant)
    }
}

#[test]
fn in_lockstep_a_backend_late_by_60_ms_changes_no_mode_and_one_that_stops_gets_damping() {
    let root = format!("lockstep-stall-{}", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let steps = Arc::new(AtomicU64::new(0));
    let plant = {
        let (root, stop, steps) = (root.clone(), stop.clone(), steps.clone());
        std::thread::spawn(move || {
            let bus = kino_bus::Bus::new(&root, "plant", source::SIM_KINEMATIC).unwrap();
            let mut io = BackendIo::open(&bus).unwrap();
            let mut b = Stalling {
                plant: KinematicPlant::new(PlantConfig::default()),
                steps,
                at: 400,
                // Three times the loop's 20 ms stale limit.
                stall: Duration::from_millis(60),
            };
            let opts = RunOptions {
                lockstep: true,
                max_steps: Some(800),
                lockstep_timeout: Duration::from_secs(5),
                ..RunOptions::default()
            };
            run_backend(&mut b, &mut io, &opts, &stop)
        })
    };
    let cfg = ControlConfig {
        standup_seconds: 0.2,
        ..Default::default()
    };
    let (tx, mut rx) = rtrb::RingBuffer::new(64);
    let mut core = ControlCore::new(&cfg, None, Some(tx)).unwrap();
    let mut stats = LoopStats::default();
    let loop_stop = Arc::new(AtomicBool::new(false));
    let control = {
        let (root, loop_stop) = (root.clone(), loop_stop.clone());
        std::thread::spawn(move || {
            let bus = kino_bus::Bus::new(&root, "control", source::CONTROL).unwrap();
            let mut io = LoopIo::open(&bus).unwrap();
            let opts = LoopOptions {
                lockstep: true,
                max_ticks: None,
                rt_ok: false,
            };
            kino_control::run_loop(&mut core, &mut io, &mut stats, &opts, &loop_stop);
            (core, stats)
        })
    };
    let backend = plant.join().unwrap();
    // The plant stopped after 800 steps: the loop waits 0.5 s for a state that does not come, ticks with the old
    // one, finds it stale and damps.
    std::thread::sleep(Duration::from_millis(1500));
    loop_stop.store(true, Ordering::Relaxed);
    let (core, stats) = control.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    assert_eq!(backend.steps, 800, "{backend:?}");
    assert_eq!(backend.lockstep_waits_timed_out, 0, "{backend:?}");
    let mut modes = Vec::new();
    while let Ok(ev) = rx.pop() {
        modes.push((ev.tick, ev.from, ev.to));
    }
    // Start-up damping → stand-up → hold, then nothing through the stall at step 400 until the plant stopped for
    // good (one tick per state: 800 of them, and those before the first state came).
    assert_eq!(modes.len(), 3, "{modes:?}");
    assert_eq!(modes[0].2, ControlMode::StandUp, "{modes:?}");
    assert_eq!(modes[1].2, ControlMode::HoldPose, "{modes:?}");
    assert_eq!(modes[2].2, ControlMode::Damping, "{modes:?}");
    assert!(modes[2].0 > 800, "{modes:?}");
    assert_eq!(core.mode(), ControlMode::Damping);
    assert!(stats.ticks > 800, "{}", stats.ticks);
}
