//! SIGINT/SIGTERM → a stop flag that loops poll (async-signal-safe: the handler only stores an atomic).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static LAST_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    LAST_SIGNAL.store(sig, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// Installs handlers for SIGINT and SIGTERM and returns the flag they set.
pub fn install_stop_handlers() -> &'static AtomicBool {
    // SAFETY: the handler is async-signal-safe (two atomic stores); sigaction is given a zeroed, valid struct.
    unsafe {
        let mut sa: libc::sigaction = core::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        sa.sa_flags = 0;
        libc::sigaction(libc::SIGINT, &sa, core::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, core::ptr::null_mut());
    }
    &STOP
}

/// The flag the handlers set (also settable by the program itself).
pub fn stop_flag() -> &'static AtomicBool {
    &STOP
}

/// The last signal received (0 = none).
pub fn last_signal() -> i32 {
    LAST_SIGNAL.load(Ordering::SeqCst)
}
