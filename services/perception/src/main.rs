//! `perception`: the head camera's AprilTags → the object's state on the bus (flagged as perceived, with the age
//! of the last detection), until SIGINT/SIGTERM. A low-priority process: the launch file gives it a nice level
//! and keeps it off the control CPU; the detector runs on one thread.
use anyhow::Context;
use clap::Parser;
use ipc_schemas::{camera_id, source, CameraFrame, ObjectState, RobotState};
use kino_perception::TrackConfig;
use kino_perception_service::Perceiver;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "perception",
    about = "KINO perception: the object's pose from the head camera's AprilTags"
)]
struct Args {
    /// Bus root.
    #[arg(long, default_value = "kino")]
    root: String,
    /// Publish the object state at this rate, Hz (between detections the held pose, growing older).
    #[arg(long, default_value_t = 50.0)]
    rate_hz: f64,
    /// Report a pose this long after the last detection, s (then `valid` 0).
    #[arg(long, default_value_t = 2.0)]
    hold_s: f64,
    /// Take the object's pose from a motion-capture bridge instead of the head camera: UDP datagrams on this
    /// address (e.g. 127.0.0.1:9870), one JSON pose each (see `kino_perception_service::mocap`).
    #[arg(long, value_name = "ADDR:PORT")]
    mocap_udp: Option<std::net::SocketAddr>,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    anyhow::ensure!(
        args.rate_hz.is_finite()
            && args.rate_hz > 0.0
            && args.hold_s.is_finite()
            && args.hold_s >= 0.0,
        "--rate-hz must be > 0 and --hold-s ≥ 0 (got {} and {})",
        args.rate_hz,
        args.hold_s
    );
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `on_signal` only stores to an atomic (async-signal-safe) and lives as long as the process.
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }
    let mut perceiver = Perceiver::new(TrackConfig {
        hold_s: args.hold_s,
        ..Default::default()
    })
    .context("the robot description's head camera")?;
    let bus = kino_bus::Bus::new(&args.root, "perception", source::PERCEPTION)
        .context("opening the bus")?;
    let mut camera = bus
        .subscriber::<CameraFrame>()
        .context("the camera topic")?;
    let mut state = bus
        .subscriber::<RobotState>()
        .context("the robot state topic")?;
    let mut object = bus
        .publisher::<ObjectState>()
        .context("the object state topic")?;
    let mocap = match args.mocap_udp {
        Some(addr) => {
            let sock = std::net::UdpSocket::bind(addr)
                .with_context(|| format!("--mocap-udp {addr}: binding the socket"))?;
            sock.set_nonblocking(true)
                .context("--mocap-udp: a non-blocking socket")?;
            eprintln!(
                "perception: motion capture on udp {} → {}",
                sock.local_addr().map_or(addr, |a| a),
                object.service()
            );
            Some(sock)
        }
        None => {
            eprintln!("perception: head camera → {}", object.service());
            None
        }
    };
    let mut datagram = [0u8; kino_perception_service::mocap::MAX_DATAGRAM + 1];
    let (mut mocap_poses, mut mocap_refused) = (0u64, 0u64);
    let period_ns = (1e9 / args.rate_hz) as u64;
    let mut next_pub = ipc_schemas::monotonic_ns();
    let mut qpos = [0.0f64; 36];
    let mut have_state = false;
    while !STOP.load(Ordering::SeqCst) {
        while state.next().context("reading the robot state")?.is_some() {}
        // The configuration the latest robot state reports: the camera's pose for a frame, the palms for the hold.
        if let Some(s) = state.latest() {
            have_state = kino_perception_service::qpos_of(s, &mut qpos);
        }
        let mut busy = false;
        if let Some(sock) = &mocap {
            loop {
                let n = match sock.recv(&mut datagram) {
                    Ok(n) => n,
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) => return Err(e).context("--mocap-udp: receiving"),
                };
                busy = true;
                let now = secs(ipc_schemas::monotonic_ns());
                let parsed =
                    kino_perception_service::mocap::parse(&datagram[..n], |o| perceiver.knows(o));
                match parsed {
                    Ok(p) => {
                        perceiver.mocap(now, &p, have_state.then_some(&qpos[..]));
                        mocap_poses += 1;
                    }
                    Err(e) => {
                        mocap_refused += 1;
                        // The first few in full, then one in a thousand: a misconfigured bridge floods.
                        if mocap_refused <= 5 || mocap_refused.is_multiple_of(1000) {
                            eprintln!("perception: refused ({mocap_refused} so far): {e}");
                        }
                    }
                }
            }
        }
        while let Some(f) = camera.next().context("reading the camera")? {
            if f.camera != camera_id::HEAD || !have_state || mocap.is_some() {
                continue;
            }
            busy = true;
            if let Err(e) = perceiver.frame(
                secs(f.header.stamp_ns),
                f.width as usize,
                f.height as usize,
                f.pixels(),
                &qpos,
            ) {
                eprintln!("perception: frame {} refused: {e}", f.header.seq);
            }
        }
        let now = ipc_schemas::monotonic_ns();
        if now >= next_pub {
            next_pub = now + period_ns;
            let o = perceiver.object_state(secs(now), have_state.then_some(&qpos[..]));
            object.publish(&o).context("publishing the object state")?;
        }
        if !busy {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let c = perceiver.counts;
    let t = perceiver.track_counts();
    let h = perceiver.hold_counts();
    eprintln!(
        "perception: {} frames, object seen in {}, {} tag detections refused, {} poses inside the floor refused; {mocap_poses} mocap poses, {mocap_refused} refused; track: {} accepted, {} outliers, {} dropped; hands: {} grips, {} releases",
        c.frames, c.frames_with_object, c.rejected_tags, c.inside_floor, t.accepted, t.outliers, t.dropped, h.grips, h.releases
    );
    Ok(())
}
