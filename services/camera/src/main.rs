//! `camera`: the head camera's V4L2 colour stream → `CameraFrame`s (camera `head`, RGB8) on the bus, for the
//! perception process, until SIGINT/SIGTERM. On the G1 `--device` is the RealSense's colour node (a udev rule gives
//! it a stable name: the D435 enumerates several `/dev/video*` nodes and their numbers change between boots).
//! Frames are stamped with CLOCK_MONOTONIC when they are dequeued (the bus's clock; `uvcvideo`'s own buffer
//! timestamps are on the same clock, at the frame's first USB packet, one frame period or less earlier).
use anyhow::Context;
use clap::Parser;
use ipc_schemas::{source, CameraFrame, Header};
use kino_camera_service::V4l2Camera;
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

#[derive(Parser)]
#[command(
    name = "camera",
    about = "KINO camera: a V4L2 colour stream (the head RealSense) → head-camera frames on the bus"
)]
struct Args {
    /// Bus root.
    #[arg(long, default_value = "kino")]
    root: String,
    /// The V4L2 capture node (e.g. /dev/video4, or the udev rule's /dev/kino-head-camera).
    #[arg(long)]
    device: PathBuf,
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Publish at most this many frames per second (the device streams at its own rate; the rest are dropped
    /// here, not queued: perception wants the newest frame).
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
}

/// Waits up to `timeout_ms` for the device to have a frame; false on timeout or a signal.
fn readable(fd: libc::c_int, timeout_ms: i32) -> bool {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd for the duration of the call.
    let n = unsafe { libc::poll(&mut p, 1, timeout_ms) };
    n > 0 && p.revents & (libc::POLLIN | libc::POLLERR) != 0
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    anyhow::ensure!(
        args.rate_hz.is_finite() && args.rate_hz > 0.0,
        "--rate-hz must be > 0 (got {})",
        args.rate_hz
    );
    // Without SA_RESTART: a signal ends the wait for a frame at once.
    let stop = kino_rt::signals::install_stop_handlers();
    let mut cam = V4l2Camera::open(&args.device, args.width, args.height)?;
    let bus =
        kino_bus::Bus::new(&args.root, "camera", source::CAMERA).context("opening the bus")?;
    let mut publisher = bus.publisher::<CameraFrame>().context("the camera topic")?;
    eprintln!(
        "camera: {} ({:?}) → {} at ≤ {} Hz",
        args.device.display(),
        cam.layout(),
        publisher.service(),
        args.rate_hz
    );
    let mut frame = Box::<CameraFrame>::default();
    let period_ns = (1e9 / args.rate_hz) as u64;
    let (mut next_ns, mut seq, mut waited_ms) = (0u64, 0u64, 0u64);
    while !stop.load(Ordering::SeqCst) {
        if !readable(cam.stream_fd().as_raw_fd(), 200) {
            waited_ms += 200;
            if waited_ms.is_multiple_of(5000) {
                eprintln!(
                    "camera: {}: no frame for {} s",
                    args.device.display(),
                    waited_ms / 1000
                );
            }
            continue;
        }
        waited_ms = 0;
        let t = ipc_schemas::monotonic_ns();
        // Every frame is dequeued (the driver's queue never fills); only those due are converted and sent.
        let due = t >= next_ns;
        if !cam.next(due.then_some(&mut *frame))? || !due {
            continue;
        }
        next_ns = t + period_ns;
        seq += 1;
        frame.header = Header {
            seq,
            stamp_ns: t,
            source: source::CAMERA,
            _reserved: 0,
        };
        publisher
            .publish_as_is(&frame)
            .context("publishing a frame")?;
    }
    let c = cam.counts();
    eprintln!(
        "camera: {} good frames, {} published, {} refused (flagged corrupt or short)",
        c.frames, seq, c.bad
    );
    Ok(())
}
