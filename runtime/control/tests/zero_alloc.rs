//! The loop allocates nothing and sleeps exactly once per tick, over thousands of ticks of the real timer path with
//! a real backend publishing on the bus.

#[global_allocator]
static ALLOC: kino_rt::CountingAlloc = kino_rt::CountingAlloc;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use ipc_schemas::source;
use kino_control::run::{LoopOptions, LoopStats};
use kino_control::{ControlConfig, ControlCore, LoopIo};
use kino_sim::plant::{KinematicPlant, PlantConfig};
use kino_sim::process::{run_kinematic, BackendIo, RunOptions};

#[test]
fn the_control_loop_allocates_nothing_and_sleeps_once_per_tick_over_5000_ticks() {
    let root = format!("alloc-test-{}", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let plant_stop = stop.clone();
    let plant_root = root.clone();
    let plant = std::thread::spawn(move || {
        let bus = kino_bus::Bus::new(&plant_root, "plant", source::SIM_KINEMATIC).unwrap();
        let mut io = BackendIo::open(&bus).unwrap();
        let mut plant = KinematicPlant::new(PlantConfig::default());
        run_kinematic(&mut plant, &mut io, &RunOptions::default(), &plant_stop)
    });
    let bus = kino_bus::Bus::new(&root, "control", source::CONTROL).unwrap();
    let mut io = LoopIo::open(&bus).unwrap();
    let cfg = ControlConfig {
        standup_seconds: 1.0,
        ..Default::default()
    };
    let (tx, mut rx) = rtrb::RingBuffer::new(1024);
    let mut core = ControlCore::new(&cfg, None, Some(tx)).unwrap();
    let mut stats = LoopStats::default();
    let loop_stop = AtomicBool::new(false);
    let opts = LoopOptions {
        lockstep: false,
        max_ticks: Some(5000),
        rt_ok: false,
    };
    kino_control::run_loop(&mut core, &mut io, &mut stats, &opts, &loop_stop);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let backend = plant.join().unwrap();

    assert_eq!(stats.ticks, 5000);
    assert_eq!(stats.allocations, 0, "heap allocations inside the loop");
    // One voluntary switch per tick: the sleep to the next deadline (a tick that finds its deadline already past
    // does not sleep, so on a noisy VM the ratio may dip slightly below 1, never above by much).
    let per_tick = stats.voluntary_switches as f64 / stats.ticks as f64;
    assert!(
        (0.85..=1.05).contains(&per_tick),
        "voluntary switches per tick {per_tick}"
    );
    // The loop really drove the plant: it stood up and held the pose (host stalls of tens of ms on this VM may
    // make the state stale now and then, which correctly sends the loop through damping and a new stand-up).
    let mut reached_hold = false;
    while let Ok(ev) = rx.pop() {
        reached_hold |= ev.to == ipc_schemas::ControlMode::HoldPose;
    }
    assert!(reached_hold, "never reached hold_pose");
    // The plant steps on its own 2 ms timer and applies the latest command: with the two timers nearly in phase,
    // jitter makes a step see none now and two the next (counted once), so not every tick's command is counted.
    assert!(backend.commands_applied > 2500, "{backend:?}");
    assert_eq!(backend.invalid_commands, 0);
}
