//! Zero heap allocations per policy step and per controller tick, counted by a global allocator.
mod common;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use kino_policy::{
    ActionOutput, LoadOptions, ObservationInput, Policy, PolicyController, WeightPrecision,
};
use kino_policy_reference::testpolicy::KinoTestPolicySpec;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static COUNT_HERE: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator; only counts calls made while this thread opted in.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNT_HERE.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: p was allocated by System with layout l.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNT_HERE.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<F: FnMut()>(mut f: F) -> usize {
    let before = ALLOCS.load(Ordering::Relaxed);
    COUNT_HERE.with(|c| c.set(true));
    f();
    COUNT_HERE.with(|c| c.set(false));
    ALLOCS.load(Ordering::Relaxed) - before
}

#[test]
fn policy_steps_and_controller_ticks_allocate_nothing() {
    // The counter itself works.
    assert!(count(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);

    let walking = Policy::load_with_contract(
        common::walking_dir().join("g1_motion_lstm.onnx"),
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../weights/unitree_g1_walking.json"
        ),
        LoadOptions::default(),
    )
    .expect("walking policy");
    let spec = KinoTestPolicySpec {
        hidden: vec![128, 64],
        ..KinoTestPolicySpec::default()
    };
    let path = spec
        .ensure(&common::cache_dir("alloc"))
        .expect("generate (run tools/setup)");
    let kino = Policy::load(&path).expect("kino test policy");
    let kino_f16 = Policy::load_with(
        &path,
        LoadOptions {
            precision: Some(WeightPrecision::F16),
            isa: None,
        },
    )
    .unwrap();

    let mut raw = walking.clone();
    let obs = vec![0.1f32; raw.obs_dim()];
    let mut act = vec![0.0f32; raw.action_dim()];
    raw.step(&obs, &mut act);
    assert_eq!(
        count(|| (0..1000).for_each(|_| raw.step(&obs, &mut act))),
        0,
        "Policy::step"
    );

    for p in [walking, kino, kino_f16] {
        let mut ctl = PolicyController::new(p);
        let goal = kino_policy::GoalInput {
            has_object: true,
            ..Default::default()
        };
        let mut input = ObservationInput {
            object_valid: true,
            goal,
            ..Default::default()
        };
        let mut out = ActionOutput::default();
        ctl.step(&input, &mut out);
        let n = count(|| {
            for k in 0..3000 {
                input.time_s = k as f64 * 0.002;
                ctl.step(&input, &mut out);
            }
        });
        assert_eq!(n, 0, "PolicyController::step allocated");
        assert_eq!(ctl.policy_steps(), 300, "the policy ran every 10th tick");
        assert_eq!(
            count(|| ctl.reset()),
            0,
            "PolicyController::reset allocated"
        );
    }
}

#[test]
fn the_holosoma_loco_policies_and_their_phase_clock_allocate_nothing() {
    use kino_policy::holosoma::{contract_path, HolosomaLoco};
    for v in HolosomaLoco::ALL {
        let p = Policy::load_with_contract(
            kino_policy_reference::holosoma::onnx(v)
                .expect("holosoma-inference installed by tools/setup"),
            contract_path(),
            LoadOptions::default(),
        )
        .unwrap();
        let mut ctl = PolicyController::new(p);
        let mut input = ObservationInput::default();
        let mut out = ActionOutput::default();
        ctl.step(&input, &mut out);
        // Standing, walking, standing again: every branch of the leg-phase clock.
        let n = count(|| {
            for k in 0..3000 {
                input.velocity_command = if (1000..2000).contains(&k) {
                    [0.5, 0.0, 0.2]
                } else {
                    [0.0; 3]
                };
                ctl.step(&input, &mut out);
            }
        });
        assert_eq!(n, 0, "{}: PolicyController::step allocated", v.name());
        assert_eq!(ctl.policy_steps(), 300);
    }
}
