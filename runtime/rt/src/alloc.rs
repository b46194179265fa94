//! A counting global allocator: counts allocations made by threads that armed it, so a test (or the control
//! process itself) proves that the loop allocates nothing. Unarmed threads pay one thread-local read.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

static ARMED_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

/// Install with `#[global_allocator] static A: kino_rt::CountingAlloc = kino_rt::CountingAlloc;`.
pub struct CountingAlloc;

// SAFETY: every call is forwarded unchanged to the system allocator; counting has no effect on the memory.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's pointer and layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's pointer and layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

static TRAP_REPORTS: AtomicU64 = AtomicU64::new(0);
static TRAP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

#[inline]
fn count() {
    // try_with: the thread-local may already be destroyed during thread exit.
    if ARMED.try_with(|a| a.get()).unwrap_or(false) {
        ARMED_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        if TRAP.load(Ordering::Relaxed) && TRAP_REPORTS.fetch_add(1, Ordering::Relaxed) < 3 {
            // Debug aid (KINO_ALLOC_TRAP=1): show where an armed thread allocates. Disarm while printing.
            ARMED.with(|a| a.set(false));
            eprintln!(
                "armed allocation at:\n{}",
                std::backtrace::Backtrace::force_capture()
            );
            ARMED.with(|a| a.set(true));
        }
    }
}

/// Starts counting allocations made by the calling thread. With `KINO_ALLOC_TRAP=1` in the environment the first
/// few counted allocations print their stack (a debugging aid for real-time code).
pub fn arm() {
    if std::env::var_os("KINO_ALLOC_TRAP").is_some() {
        TRAP.store(true, Ordering::Relaxed);
    }
    ARMED.with(|a| a.set(true));
}

/// Stops counting on the calling thread.
pub fn disarm() {
    ARMED.with(|a| a.set(false));
}

/// Allocations made by armed threads so far (meaningful only when `CountingAlloc` is the global allocator).
pub fn armed_allocations() -> u64 {
    ARMED_ALLOCATIONS.load(Ordering::Relaxed)
}
