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

#[inline]
fn count() {
    // try_with: the thread-local may already be destroyed during thread exit.
    if ARMED.try_with(|a| a.get()).unwrap_or(false) {
        ARMED_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Starts counting allocations made by the calling thread.
pub fn arm() {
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
