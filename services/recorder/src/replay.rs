//! Replay: re-publishes the packed bus messages of a recording on a bus root, at the recorded timing (scaled) or
//! as fast as possible, so the executive or the retargeter can be re-run offline on recorded data.
//!
//! Messages are sent with their recorded headers (sequence number, source) byte for byte; only the time stamp is,
//! by default, shifted to "now" so consumers that judge inputs by their age accept them. Camera frames have no
//! packed form (they are recorded as images); with [`ReplayConfig::head_images`] the head camera's recorded images
//! go out as camera frames, between the robot states they were taken with, so the perception process runs on a
//! recording as it runs on the robot's camera.

use crate::read::{bus_messages, ReadError, Recorded};
use crate::sink::Sample;
use ipc_schemas::Topic;
use kino_bus::{Bus, BusError, PubSubService};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How replayed headers are stamped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StampMode {
    /// Shift every stamp by (replay start − first recorded time): relative timing kept, ages look fresh.
    Shifted,
    /// Keep the recorded stamps (bit-exact messages).
    Original,
}

/// Replay options.
#[derive(Debug, Clone)]
pub struct ReplayConfig {
    pub root: String,
    /// Playback speed relative to the recording; `None` = as fast as possible.
    pub speed: Option<f64>,
    /// Only these topics (default: every recorded topic).
    pub topics: Option<Vec<Topic>>,
    pub stamps: StampMode,
    /// Wait up to this long for at least one subscriber on every replayed topic before starting.
    pub wait_for_subscribers: Duration,
    pub node_name: String,
    /// Also publish the head camera's recorded images (`/camera/head/image`) as camera frames.
    pub head_images: bool,
}

impl ReplayConfig {
    pub fn new(root: &str) -> Self {
        Self {
            root: root.to_string(),
            speed: Some(1.0),
            topics: None,
            stamps: StampMode::Shifted,
            wait_for_subscribers: Duration::ZERO,
            node_name: format!("replay-{}", std::process::id()),
            head_images: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("sending on {topic}: {detail}")]
    Send { topic: &'static str, detail: String },
    #[error(
        "{path}: a {width}x{height} head camera image does not fit a camera frame ({max} bytes)"
    )]
    ImageTooLarge {
        path: std::path::PathBuf,
        width: usize,
        height: usize,
        max: usize,
    },
}

/// What a replay published.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    pub published: BTreeMap<String, u64>,
    pub duration_s: f64,
    /// Recorded time span, s.
    pub recorded_s: f64,
    /// Times the replay fell behind by more than 2 ms and moved its schedule rather than burst.
    pub slips: u64,
}

/// Lateness after which the schedule moves.
const LATE: Duration = Duration::from_millis(2);

/// A publisher that sends messages exactly as given (header included) on the topic's bus transport
/// ([`kino_bus::Publisher::publish_as_is`]): the typed publish re-stamps headers, which replay must not do.
pub struct RawPort<T: ipc_schemas::Message + Default> {
    publisher: kino_bus::Publisher<T>,
    /// The queue's service, to count its subscribers (`None` on a latest-value topic).
    service: Option<PubSubService<T>>,
}

impl<T: ipc_schemas::Message + Default> RawPort<T> {
    pub fn open(bus: &Bus) -> Result<Self, BusError> {
        if kino_bus::is_latest_value(T::TOPIC) {
            return Ok(Self {
                publisher: bus.publisher()?,
                service: None,
            });
        }
        let svc = bus.pubsub_service::<T>()?;
        Ok(Self {
            publisher: svc.publisher(ipc_schemas::source::UNKNOWN)?,
            service: Some(svc),
        })
    }

    /// Sends `m` as it is.
    pub fn send(&mut self, m: T) -> Result<(), ReplayError> {
        self.publisher
            .publish_as_is(&m)
            .map(|_| ())
            .map_err(|e| ReplayError::Send {
                topic: T::TOPIC.name(),
                detail: e.to_string(),
            })
    }

    /// Subscribers (queue) or readers (blackboard) connected; a blackboard reports 1 (its readers are not counted).
    pub fn subscribers(&self) -> usize {
        self.service
            .as_ref()
            .map(|s| s.number_of_subscribers())
            .unwrap_or(1)
    }
}

struct Port<T: ipc_schemas::Message + Default>(RawPort<T>);

impl<T: ipc_schemas::Message + Default> Port<T> {
    fn open(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self(RawPort::open(bus)?))
    }

    fn send(&mut self, mut m: T, stamp_shift: Option<i128>) -> Result<(), ReplayError> {
        if let Some(shift) = stamp_shift {
            let h = m.header_mut();
            h.stamp_ns = (h.stamp_ns as i128 + shift).max(0) as u64;
        }
        self.0.send(m)
    }
}

#[derive(Default)]
struct Ports {
    robot_state: Option<Port<ipc_schemas::RobotState>>,
    object_state: Option<Port<ipc_schemas::ObjectState>>,
    joint_command: Option<Port<ipc_schemas::JointCommand>>,
    goal: Option<Port<ipc_schemas::Goal>>,
    control_status: Option<Port<ipc_schemas::ControlStatus>>,
    planner_log: Option<Port<ipc_schemas::PlannerLog>>,
    safety: Option<Port<ipc_schemas::SafetyOverride>>,
    vlm_request: Option<Port<ipc_schemas::VlmRequest>>,
    vlm_reply: Option<Port<ipc_schemas::VlmReply>>,
    camera: Option<Port<ipc_schemas::CameraFrame>>,
}

fn open<T: ipc_schemas::Message + Default>(
    slot: &mut Option<Port<T>>,
    bus: &Bus,
) -> Result<(), BusError> {
    if slot.is_none() {
        *slot = Some(Port::open(bus)?);
    }
    Ok(())
}

impl Ports {
    fn open_for(&mut self, bus: &Bus, t: Topic) -> Result<(), BusError> {
        match t {
            Topic::RobotState => open(&mut self.robot_state, bus),
            Topic::ObjectState => open(&mut self.object_state, bus),
            Topic::JointCommand => open(&mut self.joint_command, bus),
            Topic::Goal => open(&mut self.goal, bus),
            Topic::ControlStatus => open(&mut self.control_status, bus),
            Topic::PlannerLog => open(&mut self.planner_log, bus),
            Topic::SafetyOverride => open(&mut self.safety, bus),
            Topic::VlmRequest => open(&mut self.vlm_request, bus),
            Topic::VlmReply => open(&mut self.vlm_reply, bus),
            Topic::Camera => open(&mut self.camera, bus),
            _ => Ok(()),
        }
    }

    fn subscribers(&self) -> Vec<usize> {
        let mut v = Vec::new();
        macro_rules! n {
            ($($f:ident),*) => { $( if let Some(p) = &self.$f { v.push(p.0.subscribers()); } )* };
        }
        n!(
            robot_state,
            object_state,
            joint_command,
            goal,
            control_status,
            planner_log,
            safety,
            vlm_request,
            vlm_reply,
            camera
        );
        v
    }

    fn send(&mut self, s: &Sample, shift: Option<i128>) -> Result<(), ReplayError> {
        fn go<T: ipc_schemas::Message + Default>(
            p: &mut Option<Port<T>>,
            m: T,
            shift: Option<i128>,
        ) -> Result<(), ReplayError> {
            match p {
                Some(p) => p.send(m, shift),
                None => Ok(()),
            }
        }
        match s {
            Sample::RobotState(m) => go(&mut self.robot_state, *m, shift),
            Sample::ObjectState(m) => go(&mut self.object_state, *m, shift),
            Sample::JointCommand(m) => go(&mut self.joint_command, *m, shift),
            Sample::Goal(m) => go(&mut self.goal, *m, shift),
            Sample::ControlStatus(m) => go(&mut self.control_status, *m, shift),
            Sample::PlannerLog(m) => go(&mut self.planner_log, **m, shift),
            Sample::SafetyOverride(m) => go(&mut self.safety, *m, shift),
            Sample::VlmRequest(m) => go(&mut self.vlm_request, **m, shift),
            Sample::VlmReply(m) => go(&mut self.vlm_reply, **m, shift),
            // Only the head camera's frames are ever replayed (see `head_frames`).
            Sample::Camera(m) => go(&mut self.camera, **m, shift),
            // Evaluation only: a replay drives the runtime with what it used, not with the simulator's truth.
            Sample::ObjectTruth(_) => Ok(()),
        }
    }
}

/// The head camera's recorded images of `path` as camera frames, stamped and numbered in recorded order.
pub fn head_frames(path: &Path) -> Result<Vec<Recorded>, ReplayError> {
    let images = crate::read::images(path, "/camera/head/image")?;
    let mut out = Vec::with_capacity(images.len());
    for (i, img) in images.into_iter().enumerate() {
        let mut f = Box::<ipc_schemas::CameraFrame>::default();
        if img.rgb.len() > f.data.len() {
            return Err(ReplayError::ImageTooLarge {
                path: path.to_path_buf(),
                width: img.width,
                height: img.height,
                max: f.data.len(),
            });
        }
        f.header.seq = i as u64 + 1;
        f.header.stamp_ns = img.log_time;
        f.header.source = ipc_schemas::source::REPLAY;
        f.width = img.width as u32;
        f.height = img.height as u32;
        f.camera = ipc_schemas::camera_id::HEAD;
        f.data[..img.rgb.len()].copy_from_slice(&img.rgb);
        out.push(Recorded {
            log_time: img.log_time,
            sample: Sample::Camera(f),
        });
    }
    Ok(out)
}

/// Replays `path` on `cfg.root` until the end of the recording or `stop`.
pub fn replay(
    path: &Path,
    cfg: &ReplayConfig,
    stop: &AtomicBool,
) -> Result<ReplayReport, ReplayError> {
    let mut msgs: Vec<Recorded> = bus_messages(path, cfg.topics.as_deref())?;
    if cfg.head_images {
        msgs.extend(head_frames(path)?);
        // Stable: a frame recorded at the same time as a robot state stays after it.
        msgs.sort_by_key(|m| m.log_time);
    }
    let bus = Bus::new(&cfg.root, &cfg.node_name, ipc_schemas::source::REPLAY)?;
    let mut ports = Ports::default();
    for m in &msgs {
        ports.open_for(&bus, crate::sink::topic(&m.sample))?;
    }
    let wait_until = Instant::now() + cfg.wait_for_subscribers;
    while Instant::now() < wait_until && ports.subscribers().contains(&0) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut published: BTreeMap<String, u64> = BTreeMap::new();
    let (Some(first), Some(last)) = (msgs.first(), msgs.last()) else {
        return Ok(ReplayReport {
            published,
            duration_s: 0.0,
            recorded_s: 0.0,
            slips: 0,
        });
    };
    let t0 = first.log_time;
    let recorded_s = (last.log_time - t0) as f64 / 1e9;
    let start = Instant::now();
    let shift = match cfg.stamps {
        StampMode::Shifted => Some(ipc_schemas::monotonic_ns() as i128 - t0 as i128),
        StampMode::Original => None,
    };
    let mut slip = Duration::ZERO;
    let mut slips = 0u64;
    for m in &msgs {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        if let Some(speed) = cfg.speed.filter(|s| *s > 0.0) {
            let due = Duration::from_secs_f64((m.log_time - t0) as f64 / 1e9 / speed) + slip;
            loop {
                let now = start.elapsed();
                if now >= due {
                    // Late (this process was descheduled): move the schedule instead of bursting, so the
                    // following messages keep their recorded spacing and a latest-value subscriber sees each.
                    if now - due > LATE {
                        slip += now - due;
                        slips += 1;
                    }
                    break;
                }
                // Sleep most of the way, then finish the last 200 µs with short sleeps.
                std::thread::sleep(
                    (due - now)
                        .saturating_sub(Duration::from_micros(200))
                        .max(Duration::from_micros(50)),
                );
            }
        }
        ports.send(&m.sample, shift)?;
        *published
            .entry(crate::sink::topic(&m.sample).name().to_string())
            .or_default() += 1;
    }
    Ok(ReplayReport {
        published,
        duration_s: start.elapsed().as_secs_f64(),
        recorded_s,
        slips,
    })
}
