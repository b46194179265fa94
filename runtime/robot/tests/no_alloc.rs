//! Forward kinematics, Jacobians and integration allocate nothing once the workspace exists.
use glam::DVec3;
use kino_robot::{G1Frames, Model};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only the measuring thread counts: the test harness's own threads allocate when they like (4 allocations
    // landed in the window on a loaded CI run).
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards every call to the system allocator unchanged; only counts allocations.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` above, i.e. from System.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn forward_kinematics_jacobians_and_integration_do_not_allocate_after_set_up() {
    let model = Model::g1();
    let frames = G1Frames::new(&model).unwrap();
    let mut kin = model.kinematics();
    let mut q = model.qpos_zero();
    q[7..].copy_from_slice(&kino_robot::default_pose());
    let v = vec![0.01; model.nv()];
    let mut jp = vec![DVec3::ZERO; model.nv()];
    let mut jr = vec![DVec3::ZERO; model.nv()];
    let before = ALLOCS.load(Ordering::SeqCst);
    ARMED.with(|a| a.set(true));
    for _ in 0..1000 {
        model.forward(&q, &mut kin);
        for f in [
            frames.left_palm,
            frames.right_foot,
            frames.pelvis,
            frames.torso,
        ] {
            model.jacobian(&kin, f, &mut jp, &mut jr);
        }
        model.integrate(&mut q, &v, 0.01);
    }
    ARMED.with(|a| a.set(false));
    assert_eq!(ALLOCS.load(Ordering::SeqCst) - before, 0);
}
