//! `retarget`: serves `RetargetRequest` → `RetargetResponse` on the bus under `--root` until SIGINT/SIGTERM.
use anyhow::Context;
use clap::Parser;
use ipc_schemas::{source, status, RetargetRequest, RetargetResponse, Text, Topic};
use kino_retarget::{Method, Retargeter};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "retarget",
    about = "KINO keyframe retargeting service (box-normalised transform + IK)"
)]
struct Args {
    /// Bus root: the service is kino/<root>/v<schema>/retarget.
    #[arg(long, default_value = "kino")]
    root: String,
    /// Sleep between polls when idle (µs).
    #[arg(long, default_value_t = 500)]
    poll_us: u64,
    /// Exit after serving this many requests (0 = run until signalled).
    #[arg(long, default_value_t = 0)]
    max_requests: u64,
    /// IK method.
    #[arg(long, default_value = "qp")]
    method: Method,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `on_signal` only stores to an atomic (async-signal-safe) and lives as long as the process.
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }
    let mut retargeter = Retargeter::default();
    retargeter.options.ik.method = args.method;
    let bus =
        kino_bus::Bus::new(&args.root, "retarget", source::RETARGET).context("opening the bus")?;
    let server = bus
        .server::<RetargetRequest, RetargetResponse>(Topic::Retarget)
        .context("opening the retarget service")?;
    eprintln!("retarget: serving {} ({:?})", server.service(), args.method);
    let mut served = 0u64;
    while !STOP.load(Ordering::SeqCst) {
        let n = server
            .serve_pending(|req| {
                // No input makes the retargeter panic by design; should a bug do it, the client still gets an answer.
                catch_unwind(AssertUnwindSafe(|| retargeter.handle(req))).unwrap_or_else(|_| {
                    RetargetResponse {
                        request_id: req.request_id,
                        status: status::INTERNAL,
                        error: Text::new("retargeter panicked").unwrap_or_default(),
                        ..Default::default()
                    }
                })
            })
            .context("serving")?;
        served += n as u64;
        if args.max_requests > 0 && served >= args.max_requests {
            break;
        }
        if n == 0 {
            std::thread::sleep(Duration::from_micros(args.poll_us));
        }
    }
    eprintln!("retarget: served {served} requests");
    Ok(())
}
