//! `path_planner`: serves `PathRequest` → `PathResponse` on the bus under `--root` until SIGINT/SIGTERM.

use anyhow::Context;
use clap::Parser;
use ipc_schemas::{source, status, PathRequest, PathResponse, Text, Topic};
use kino_path_planner::{Limits, PathService};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "path_planner",
    about = "KINO path planner service (arc / Dubins, greedy goals)"
)]
struct Args {
    /// Bus root: services are kino/<root>/v<schema>/path.
    #[arg(long, default_value = "kino")]
    root: String,
    /// Sleep between polls when idle (µs).
    #[arg(long, default_value_t = 200)]
    poll_us: u64,
    /// Exit after serving this many requests (0 = run until signalled).
    #[arg(long, default_value_t = 0)]
    max_requests: u64,
    /// Default curvature limit (1/m) for requests that leave it at 0.
    #[arg(long, default_value_t = 3.0)]
    curvature: f64,
    /// Default dense sampling step (m).
    #[arg(long, default_value_t = 0.02)]
    step: f64,
    /// Default heading-change limit between goals (degrees).
    #[arg(long, default_value_t = 45.0)]
    max_heading_deg: f64,
    /// Default displacement limit between goals (m).
    #[arg(long, default_value_t = 2.0)]
    max_step_m: f64,
    /// Arrival-heading tolerance of the single arc (degrees).
    #[arg(long, default_value_t = 10.0)]
    arc_tol_deg: f64,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn install_signal_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `on_signal` only stores to an atomic, which is async-signal-safe; the handler is a valid
        // `extern "C" fn(c_int)` for the whole life of the process.
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let defaults = Limits {
        max_curvature: args.curvature,
        sample_step_m: args.step,
        max_heading_change_rad: args.max_heading_deg.to_radians(),
        max_displacement_m: args.max_step_m,
        arc_heading_tol_rad: args.arc_tol_deg.to_radians(),
    };
    let mut service = PathService::new(defaults).context("default limits")?;
    install_signal_handlers();
    let bus = kino_bus::Bus::new(&args.root, "path_planner", source::PATH_PLANNER)
        .context("opening the bus")?;
    let server = bus
        .server::<PathRequest, PathResponse>(Topic::Path)
        .context("opening the path service")?;
    eprintln!(
        "path_planner: serving {} (defaults {defaults:?})",
        server.service()
    );

    let mut served = 0u64;
    let mut receive_errors = 0u64;
    while !STOP.load(Ordering::SeqCst) {
        let n = server.serve_pending(|req| {
            // The planner does not panic on any input; should a bug make it, the client still gets an answer.
            catch_unwind(AssertUnwindSafe(|| service.handle(req))).unwrap_or_else(|_| {
                PathResponse {
                    request_id: req.request_id,
                    status: status::INTERNAL,
                    error: Text::new("path planner panicked").unwrap_or_default(),
                    ..Default::default()
                }
            })
        });
        match n {
            Ok(0) => std::thread::sleep(Duration::from_micros(args.poll_us)),
            Ok(k) => served += k as u64,
            Err(e) => {
                receive_errors += 1;
                eprintln!("path_planner: {e}");
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        if args.max_requests > 0 && served >= args.max_requests {
            break;
        }
    }
    eprintln!("path_planner: served {served} requests, {receive_errors} receive errors; exiting");
    Ok(())
}
