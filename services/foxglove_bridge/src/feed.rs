//! A synthetic camera on a bus root, for the live view's tests and `kino bench foxglove`: the kinematic plant
//! renders no camera (only the MuJoCo backend does), and images are what fills a stalled client's queue.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use ipc_schemas::{source, CameraFrame};
use kino_bus::{Bus, BusError};

/// Publishes `w`×`h` RGB frames of camera `camera` ([`ipc_schemas::camera_id`]; a gradient whose first byte is
/// the frame number) at `hz` on `root` until `stop` is set; the thread returns how many it published.
pub fn camera_feed(
    root: &str,
    camera: u32,
    w: u32,
    h: u32,
    hz: f64,
    stop: Arc<AtomicBool>,
) -> std::io::Result<JoinHandle<Result<u64, BusError>>> {
    let root = root.to_string();
    std::thread::Builder::new()
        .name("camera-feed".into())
        // A CameraFrame is 900 kB: build it on a big stack, then move it to the heap.
        .stack_size(16 << 20)
        .spawn(move || {
            let bus = Bus::new(&root, "test-camera", source::TEST)?;
            let mut p = bus
                .pubsub_service::<CameraFrame>()?
                .publisher(source::TEST)?;
            let mut f = Box::<CameraFrame>::default();
            f.width = w;
            f.height = h;
            f.camera = camera;
            let n = (w as usize * h as usize * 3).min(f.data.len());
            for (i, b) in f.data[..n].iter_mut().enumerate() {
                *b = (i % 251) as u8;
            }
            let period = Duration::from_secs_f64(1.0 / hz.max(0.1));
            let mut frames = 0u64;
            while !stop.load(Ordering::Relaxed) {
                frames += 1;
                f.data[0] = frames as u8;
                p.publish(&f)?;
                std::thread::sleep(period);
            }
            Ok(frames)
        })
}
