//! The bridge: a **poller** thread reads the bus through the off-loop readers the recorder uses too
//! ([`kino_bus::tap`]: history readers, so no goal of the path and no mode change is missed) into a bounded
//! drop-oldest queue (counted), and a **publisher** thread turns samples
//! into the Foxglove SDK's messages at the view's rates and logs them on the SDK server's channels. Clients are
//! served by the SDK's WebSocket server behind per-client outboxes ([`crate::outbox`]).
//!
//! Nothing here talks to the control loop: it reads what the loop and the others publish, at nice 19, off the
//! loop's CPU, and never blocks a writer of the bus.

use crate::outbox::{Outbox, OutboxCounter, OutboxCounts, OutboxLimits};
use foxglove::messages::{FrameTransforms, JointStates, Log, RawImage, SceneUpdate};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use ipc_schemas::{ControlMode, ControlStatus, Goal, ModeReason};
use kino_bus::tap::{Sample, Tap, TAPPED};
use kino_viz::{due, LogLevel, RobotView, UnixClock};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Errors of starting the bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("bus: {0}")]
    Bus(#[from] kino_bus::BusError),
    #[error("Foxglove SDK: {0}")]
    Sdk(#[from] foxglove::FoxgloveError),
    #[error("serving on {addr}: {source}")]
    Listen {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("starting the bridge: {0}")]
    Start(String),
}

/// Rates of the view's channels, Hz (the bus runs faster; the view needs no more).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    pub tf_hz: f64,
    pub joints_hz: f64,
    pub markers_hz: f64,
    pub camera_hz: f64,
    pub status_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Self {
            tf_hz: 30.0,
            joints_hz: 30.0,
            markers_hz: 10.0,
            camera_hz: 5.0,
            status_hz: 10.0,
        }
    }
}

/// Configuration of one bridge.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    pub root: String,
    /// The address clients connect to (127.0.0.1:8765 by default: loopback only unless the user binds another).
    pub bind: SocketAddr,
    pub rates: Rates,
    /// The placement target (x, y) to draw, when known (the demo passes its own).
    pub target: Option<[f64; 2]>,
    /// Samples between poller and publisher; the oldest is dropped (and counted) when full.
    pub queue_capacity: usize,
    pub outbox: OutboxLimits,
    /// The SDK server's own per-client backlog (behind the outbox, which reads it at once).
    pub sdk_backlog: usize,
    pub poll_period: Duration,
    /// Where the counters are written every second (atomically), if anywhere.
    pub stats_path: Option<PathBuf>,
    pub cpus: Option<Vec<usize>>,
    pub nice: i32,
    pub node_name: String,
}

impl BridgeConfig {
    pub fn new(root: &str) -> Self {
        Self {
            root: root.into(),
            bind: SocketAddr::from(([127, 0, 0, 1], 8765)),
            rates: Rates::default(),
            target: None,
            queue_capacity: 4096,
            outbox: OutboxLimits::default(),
            sdk_backlog: 1024,
            poll_period: Duration::from_millis(2),
            stats_path: None,
            cpus: None,
            nice: 19,
            node_name: format!("foxglove-{}", std::process::id()),
        }
    }
}

/// The bus topics the bridge reads, in a fixed order (index into the counters).
pub const READ: [&str; TAPPED] = [
    "robot_state",
    "object_state",
    "joint_command",
    "goal",
    "control_status",
    "camera",
    "planner_log",
    "safety_override",
    "vlm_request",
    "vlm_reply",
    "object_truth",
];

/// The channels served, in a fixed order (index into the counters).
pub const CHANNELS: [&str; 11] = [
    "/tf",
    "/goal/tf",
    "/joint_states",
    "/joint_command",
    "/markers",
    "/camera/image",
    "/control/status",
    "/log",
    "/robot_description",
    "/foxglove_bridge/stats",
    "/camera/head/image",
];

const TF: usize = 0;
const GOAL_TF: usize = 1;
const JOINTS: usize = 2;
const COMMAND: usize = 3;
const MARKERS: usize = 4;
const CAMERA: usize = 5;
const STATUS: usize = 6;
const LOG: usize = 7;
const DESCRIPTION: usize = 8;
const STATS: usize = 9;
const HEAD_CAMERA: usize = 10;

/// A snapshot of the bridge's counters (also its `/foxglove_bridge/stats` channel and `--stats-json` file).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BridgeStats {
    /// Bus samples read, per topic.
    pub received: BTreeMap<String, u64>,
    /// Samples dropped (oldest first) because the poller → publisher queue was full.
    pub bus_queue_drops: u64,
    /// Messages logged on each channel (a channel with no subscriber logs nothing).
    pub published: BTreeMap<String, u64>,
    /// Bytes of those messages.
    pub published_bytes: u64,
    /// What the clients' outboxes wrote and dropped.
    pub outbox: OutboxCounts,
}

#[derive(Default)]
struct Counters {
    received: [AtomicU64; READ.len()],
    published: [AtomicU64; CHANNELS.len()],
    published_bytes: AtomicU64,
    queue_drops: AtomicU64,
}

/// The poller → publisher queue: bounded, the oldest sample dropped (and counted) when full.
struct DropOldest {
    q: Mutex<(VecDeque<Sample>, bool)>,
    ready: Condvar,
    capacity: usize,
}

impl DropOldest {
    fn push(&self, s: Sample, drops: &AtomicU64) {
        let mut g = self.q.lock().unwrap_or_else(|e| e.into_inner());
        if g.0.len() >= self.capacity {
            g.0.pop_front();
            drops.fetch_add(1, Ordering::Relaxed);
        }
        g.0.push_back(s);
        drop(g);
        self.ready.notify_one();
    }

    /// The next sample, waiting up to `timeout`; `Err(())` once closed and empty.
    fn pop(&self, timeout: Duration) -> Result<Option<Sample>, ()> {
        let mut g = self.q.lock().unwrap_or_else(|e| e.into_inner());
        if g.0.is_empty() && !g.1 {
            g = self
                .ready
                .wait_timeout(g, timeout)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        match g.0.pop_front() {
            Some(s) => Ok(Some(s)),
            None if g.1 => Err(()),
            None => Ok(None),
        }
    }

    fn close(&self) {
        self.q.lock().unwrap_or_else(|e| e.into_inner()).1 = true;
        self.ready.notify_all();
    }
}

/// The last message of the channels a new subscriber should see at once (the robot description, the markers,
/// the goal's ghost, the status), resent to that client when it subscribes.
#[derive(Default)]
struct Latch {
    channels: Mutex<HashMap<u64, Latched>>,
}

/// A channel and its kept messages by key (bytes, Unix log time).
type Latched = (Arc<RawChannel>, BTreeMap<String, (Vec<u8>, u64)>);

impl Latch {
    fn keep(&self, ch: &Arc<RawChannel>, key: &str, bytes: &[u8], unix_ns: u64) {
        let mut m = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        let e = m
            .entry(u64::from(ch.id()))
            .or_insert_with(|| (ch.clone(), BTreeMap::new()));
        e.1.insert(key.to_string(), (bytes.to_vec(), unix_ns));
    }
}

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let Some(sink) = client.sink_id() else { return };
        let m = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((ch, kept)) = m.get(&u64::from(channel.id())) {
            for (bytes, t) in kept.values() {
                ch.log_with_meta_to_sink(bytes, PartialMetadata::with_log_time(*t), Some(sink));
            }
        }
    }
}

/// A running bridge.
pub struct Bridge {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    outbox: Option<Outbox>,
    server: Option<foxglove::WebSocketServerHandle>,
    poller: Option<JoinHandle<()>>,
    publisher: Option<JoinHandle<()>>,
    runtime: Option<tokio::runtime::Runtime>,
    stats_final: Option<BridgeStats>,
    /// The SDK context of the channels and the server's clients: dropping it would close them all.
    _context: Arc<Context>,
}

fn lower_priority(cfg: &BridgeConfig) {
    // Best effort, as for the recorder: a bridge without these still serves.
    let _ = kino_rt::set_nice(cfg.nice);
    if let Some(cpus) = &cfg.cpus {
        let _ = kino_rt::set_affinity_set(cpus);
    }
}

fn raw(
    ctx: &Arc<Context>,
    topic: &str,
    encoding: &str,
    schema: Schema,
) -> Result<Arc<RawChannel>, BridgeError> {
    Ok(foxglove::ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding(encoding)
        .schema(schema)
        .build_raw()?)
}

fn json_schema(title: &str, v: serde_json::Value) -> Schema {
    let mut v = v;
    v["title"] = title.into();
    Schema::new(
        title,
        "jsonschema",
        serde_json::to_vec(&v).unwrap_or_default(),
    )
}

fn channels(ctx: &Arc<Context>) -> Result<Vec<Arc<RawChannel>>, BridgeError> {
    use kino_viz::schema_of;
    let status = serde_json::json!({"type": "object", "properties": {
        "mode": {"type": "string"}, "mode_reason": {"type": "string"}, "goal_id": {"type": "integer"},
        "root_err_m": {"type": "number"}, "joint_rmse_rad": {"type": "number"}, "object_err_m": {"type": "number"},
        "stationary": {"type": "boolean"}, "rt_ok": {"type": "boolean"}, "ticks": {"type": "integer"},
        "overruns": {"type": "integer"}, "skipped_ticks": {"type": "integer"},
        "loop_allocations": {"type": "integer"}, "safety_interventions": {"type": "integer"},
        "wake_p99_us": {"type": "number"}, "compute_p99_us": {"type": "number"}}});
    let text = serde_json::json!({"type": "object", "properties": {"data": {"type": "string"}}});
    let stats = serde_json::json!({"type": "object"});
    Ok(vec![
        raw(
            ctx,
            CHANNELS[TF],
            "protobuf",
            schema_of::<FrameTransforms>(),
        )?,
        raw(
            ctx,
            CHANNELS[GOAL_TF],
            "protobuf",
            schema_of::<FrameTransforms>(),
        )?,
        raw(
            ctx,
            CHANNELS[JOINTS],
            "protobuf",
            schema_of::<JointStates>(),
        )?,
        raw(
            ctx,
            CHANNELS[COMMAND],
            "protobuf",
            schema_of::<JointStates>(),
        )?,
        raw(
            ctx,
            CHANNELS[MARKERS],
            "protobuf",
            schema_of::<SceneUpdate>(),
        )?,
        raw(ctx, CHANNELS[CAMERA], "protobuf", schema_of::<RawImage>())?,
        raw(
            ctx,
            CHANNELS[STATUS],
            "json",
            json_schema("kino.ControlStatusView", status),
        )?,
        raw(ctx, CHANNELS[LOG], "protobuf", schema_of::<Log>())?,
        // The URDF as text (`data`), as the 3D panel's URDF layer reads a description topic.
        raw(
            ctx,
            CHANNELS[DESCRIPTION],
            "json",
            json_schema("std_msgs/String", text),
        )?,
        raw(
            ctx,
            CHANNELS[STATS],
            "json",
            json_schema("kino.FoxgloveBridgeStats", stats),
        )?,
        raw(
            ctx,
            CHANNELS[HEAD_CAMERA],
            "protobuf",
            schema_of::<RawImage>(),
        )?,
    ])
}

impl Bridge {
    /// Starts serving `cfg.root` on `cfg.bind`. Fails when the address cannot be bound or the bus not opened.
    pub fn start(cfg: BridgeConfig) -> Result<Bridge, BridgeError> {
        lower_priority(&cfg);
        // One worker thread: the server's work is small, and the SDK's default runtime takes every core.
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("fox-sdk")
            .enable_all()
            .build()
            .map_err(|e| BridgeError::Start(format!("tokio runtime: {e}")))?;
        let ctx = Context::new();
        let latch = Arc::new(Latch::default());
        let chans = channels(&ctx)?;
        let server = WebSocketServer::new()
            .name(format!("kino-rt ({})", cfg.root))
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .listener(latch.clone())
            .message_backlog_size(cfg.sdk_backlog)
            .tokio_runtime(runtime.handle())
            .start_blocking()?;
        let upstream = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let outbox = Outbox::start(cfg.bind, upstream, cfg.outbox).map_err(|source| {
            BridgeError::Listen {
                addr: cfg.bind,
                source,
            }
        })?;
        let addr = outbox.local_addr();
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(Counters::default());
        let queue = Arc::new(DropOldest {
            q: Mutex::new((VecDeque::new(), false)),
            ready: Condvar::new(),
            capacity: cfg.queue_capacity.max(1),
        });
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let poller = {
            let (cfg, stop, counters, queue) =
                (cfg.clone(), stop.clone(), counters.clone(), queue.clone());
            std::thread::Builder::new()
                .name("fox-poll".into())
                // Camera frames (900 kB) pass through this thread's stack.
                .stack_size(32 << 20)
                .spawn(move || poll_loop(&cfg, &stop, &counters, &queue, ready_tx))
                .map_err(|e| BridgeError::Start(e.to_string()))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = poller.join();
                return Err(e.into());
            }
            Err(_) => {
                return Err(BridgeError::Start(
                    "the poller ended during start-up".into(),
                ))
            }
        }
        let publisher = {
            let mut p = Publisher::new(&cfg, chans, latch, counters.clone(), outbox.counter());
            let queue = queue.clone();
            std::thread::Builder::new()
                .name("fox-pub".into())
                .spawn(move || p.run(&queue))
                .map_err(|e| BridgeError::Start(e.to_string()))?
        };
        let bridge = Bridge {
            addr,
            stop,
            counters,
            outbox: Some(outbox),
            server: Some(server),
            poller: Some(poller),
            publisher: Some(publisher),
            runtime: Some(runtime),
            stats_final: None,
            _context: ctx,
        };
        Ok(bridge)
    }

    /// The address clients connect to.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn stats(&self) -> BridgeStats {
        stats_of(
            &self.counters,
            self.outbox.as_ref().map(Outbox::counts).unwrap_or_default(),
        )
    }

    /// Stops reading, closes every client and the server; the final counters.
    pub fn stop(mut self) -> BridgeStats {
        self.shutdown();
        self.stats_final
            .take()
            .unwrap_or_else(|| stats_of(&self.counters, OutboxCounts::default()))
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(p) = self.poller.take() {
            let _ = p.join();
        }
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
        let counts = self.outbox.take().map(Outbox::stop).unwrap_or_default();
        self.stats_final = Some(stats_of(&self.counters, counts));
        if let (Some(s), Some(rt)) = (self.server.take(), self.runtime.as_ref()) {
            // The SDK's stop spawns onto the runtime it runs on.
            let _enter = rt.enter();
            let h = s.stop();
            let _ = rt.block_on(tokio::time::timeout(Duration::from_secs(2), h.wait()));
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_secs(1));
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        if self.poller.is_some() {
            self.shutdown();
        }
    }
}

fn stats_of(c: &Counters, outbox: OutboxCounts) -> BridgeStats {
    BridgeStats {
        received: READ
            .iter()
            .zip(&c.received)
            .map(|(n, a)| (n.to_string(), a.load(Ordering::Relaxed)))
            .collect(),
        bus_queue_drops: c.queue_drops.load(Ordering::Relaxed),
        published: CHANNELS
            .iter()
            .zip(&c.published)
            .map(|(n, a)| (n.to_string(), a.load(Ordering::Relaxed)))
            .collect(),
        published_bytes: c.published_bytes.load(Ordering::Relaxed),
        outbox,
    }
}

fn poll_loop(
    cfg: &BridgeConfig,
    stop: &AtomicBool,
    c: &Counters,
    q: &DropOldest,
    ready: std::sync::mpsc::SyncSender<Result<(), kino_bus::BusError>>,
) {
    // iceoryx2 ports are single-threaded: the node and its readers live in this thread.
    let mut tap = match Tap::open(&cfg.root, &cfg.node_name) {
        Ok(t) => {
            let _ = ready.send(Ok(()));
            t
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            q.close();
            return;
        }
    };
    while !stop.load(Ordering::SeqCst) {
        tap.drain(|s| {
            c.received[s.index()].fetch_add(1, Ordering::Relaxed);
            q.push(s, &c.queue_drops);
        });
        std::thread::sleep(cfg.poll_period);
    }
    q.close();
}

/// Turns samples into the view's messages.
struct Publisher {
    rates: Rates,
    target: Option<[f64; 2]>,
    stats_path: Option<PathBuf>,
    chans: Vec<Arc<RawChannel>>,
    latch: Arc<Latch>,
    counters: Arc<Counters>,
    outbox: OutboxCounter,
    clock: UnixClock,
    robot: RobotView,
    ghost: RobotView,
    urdf: Vec<u8>,
    buf: Vec<u8>,
    last: [Option<u64>; CHANNELS.len()],
    last_object: Option<u64>,
    object_half: Option<[f32; 3]>,
    /// The greedy goals since the last keyframe goal (the path as the executive walks it).
    path: Vec<[f32; 3]>,
    last_goal_id: u64,
    last_mode: Option<(u32, u32)>,
}

impl Publisher {
    fn new(
        cfg: &BridgeConfig,
        chans: Vec<Arc<RawChannel>>,
        latch: Arc<Latch>,
        counters: Arc<Counters>,
        outbox: OutboxCounter,
    ) -> Self {
        let robot = RobotView::g1("");
        let urdf = serde_json::to_vec(&serde_json::json!({"data": kino_viz::urdf(robot.model())}))
            .unwrap_or_default();
        Self {
            rates: cfg.rates,
            target: cfg.target,
            stats_path: cfg.stats_path.clone(),
            chans,
            latch,
            counters,
            outbox,
            clock: UnixClock::now(),
            robot,
            ghost: RobotView::g1(kino_viz::GOAL_PREFIX),
            urdf,
            buf: Vec::with_capacity(16 << 10),
            last: [None; CHANNELS.len()],
            last_object: None,
            object_half: None,
            path: Vec::new(),
            last_goal_id: 0,
            last_mode: None,
        }
    }

    fn log_bytes(&self, ch: usize, bytes: &[u8], unix_ns: u64) {
        self.chans[ch].log_with_meta(bytes, PartialMetadata::with_log_time(unix_ns));
        self.counters.published[ch].fetch_add(1, Ordering::Relaxed);
        self.counters
            .published_bytes
            .fetch_add(bytes.len() as u64, Ordering::Relaxed);
    }

    /// Encodes and logs `m` when a client listens; `latch_key` keeps it for later subscribers too.
    fn put<T: foxglove::Encode>(
        &mut self,
        ch: usize,
        m: &T,
        unix_ns: u64,
        latch_key: Option<&str>,
    ) {
        let listened = self.chans[ch].has_sinks();
        if !listened && latch_key.is_none() {
            return;
        }
        let mut buf = std::mem::take(&mut self.buf);
        kino_viz::encode(m, &mut buf);
        if let Some(k) = latch_key {
            self.latch.keep(&self.chans[ch], k, &buf, unix_ns);
        }
        if listened {
            self.log_bytes(ch, &buf, unix_ns);
        }
        self.buf = buf;
    }

    fn put_json(
        &mut self,
        ch: usize,
        v: &serde_json::Value,
        unix_ns: u64,
        latch_key: Option<&str>,
    ) {
        let bytes = serde_json::to_vec(v).unwrap_or_default();
        if let Some(k) = latch_key {
            self.latch.keep(&self.chans[ch], k, &bytes, unix_ns);
        }
        if self.chans[ch].has_sinks() {
            self.log_bytes(ch, &bytes, unix_ns);
        }
    }

    fn log(&mut self, level: LogLevel, name: &str, text: String, unix_ns: u64) {
        let m = kino_viz::log(kino_viz::timestamp(unix_ns), level, name, text);
        self.put(LOG, &m, unix_ns, None);
    }

    fn run(&mut self, q: &DropOldest) {
        let now = self.clock.unix_ns(ipc_schemas::monotonic_ns());
        let urdf = std::mem::take(&mut self.urdf);
        self.latch
            .keep(&self.chans[DESCRIPTION], "urdf", &urdf, now);
        if let Some(t) = self.target {
            let e = kino_viz::target_entity(t, kino_viz::timestamp(now));
            self.put(
                MARKERS,
                &kino_viz::scene_update(vec![e]),
                now,
                Some("target"),
            );
        }
        let mut last_stats = Instant::now();
        loop {
            match q.pop(Duration::from_millis(100)) {
                Ok(Some(s)) => self.handle(s),
                Ok(None) => {}
                Err(()) => break,
            }
            if last_stats.elapsed() >= Duration::from_secs(1) {
                last_stats = Instant::now();
                self.write_stats();
            }
        }
        self.write_stats();
    }

    fn write_stats(&mut self) {
        let s = stats_of(&self.counters, self.outbox.counts());
        let now = self.clock.unix_ns(ipc_schemas::monotonic_ns());
        if let Ok(v) = serde_json::to_value(&s) {
            self.put_json(STATS, &v, now, None);
        }
        if let Some(p) = &self.stats_path {
            let tmp = p.with_extension("tmp");
            if std::fs::write(&tmp, serde_json::to_vec(&s).unwrap_or_default()).is_ok() {
                let _ = std::fs::rename(&tmp, p);
            }
        }
    }

    fn handle(&mut self, s: Sample) {
        let mono = ipc_schemas::monotonic_ns();
        let stamp_of = |h: &ipc_schemas::Header| if h.stamp_ns != 0 { h.stamp_ns } else { mono };
        match s {
            Sample::RobotState(m) => {
                let t = self.clock.unix_ns(stamp_of(&m.header));
                let ts = kino_viz::timestamp(t);
                if due(&mut self.last[TF], mono, self.rates.tf_hz) && self.chans[TF].has_sinks() {
                    if let Some(tfs) = self.robot.transforms(m.root_pos, m.root_quat, &m.q, ts) {
                        self.put(TF, &tfs, t, None);
                    }
                }
                if due(&mut self.last[JOINTS], mono, self.rates.joints_hz)
                    && self.chans[JOINTS].has_sinks()
                {
                    self.put(
                        JOINTS,
                        &kino_viz::joint_states(&m.q, &m.dq, &m.tau, ts),
                        t,
                        None,
                    );
                }
            }
            Sample::JointCommand(m) => {
                let t = self.clock.unix_ns(stamp_of(&m.header));
                if due(&mut self.last[COMMAND], mono, self.rates.joints_hz)
                    && self.chans[COMMAND].has_sinks()
                {
                    let js = kino_viz::joint_states(&m.q, &m.dq, &m.tau_ff, kino_viz::timestamp(t));
                    self.put(COMMAND, &js, t, None);
                }
            }
            Sample::ObjectState(m) => {
                self.object_half = Some(m.half_extents);
                let t = self.clock.unix_ns(stamp_of(&m.header));
                if due(&mut self.last_object, mono, self.rates.markers_hz) {
                    let e = kino_viz::object_entity(&m, kino_viz::timestamp(t));
                    self.put(MARKERS, &kino_viz::scene_update(vec![e]), t, Some("object"));
                }
            }
            Sample::Goal(g) => self.goal(&g, stamp_of(&g.header)),
            Sample::ControlStatus(m) => self.status(&m, stamp_of(&m.header), mono),
            Sample::Camera(f) => {
                let t = self.clock.unix_ns(stamp_of(&f.header));
                // The head camera's image is in its description frame (on /tf); the third-person view has none.
                let (ch, frame_id) = if f.camera == ipc_schemas::camera_id::HEAD {
                    (HEAD_CAMERA, "d435_link")
                } else {
                    (CAMERA, "camera")
                };
                if due(&mut self.last[ch], mono, self.rates.camera_hz) && self.chans[ch].has_sinks()
                {
                    let img = kino_viz::raw_image(
                        kino_viz::timestamp(t),
                        frame_id,
                        f.width,
                        f.height,
                        f.pixels(),
                    );
                    self.put(ch, &img, t, None);
                }
            }
            Sample::PlannerLog(m) => {
                let t = self.clock.unix_ns(stamp_of(&m.header));
                let text = m.json.as_str().unwrap_or("<invalid text>");
                // The executive's records are {"t_s", "seq", "event"}: the event is the line to show.
                let line = serde_json::from_str::<serde_json::Value>(text)
                    .ok()
                    .and_then(|v| v["event"].as_str().map(str::to_string))
                    .unwrap_or_else(|| text.to_string());
                self.log(LogLevel::Info, "executive", line, t);
            }
            Sample::SafetyOverride(m) => {
                let t = self.clock.unix_ns(stamp_of(&m.header));
                let mode = ControlMode::from_u32(m.mode).map_or("unknown", ControlMode::name);
                let reason = m.reason.as_str().unwrap_or("");
                self.log(
                    LogLevel::Warning,
                    "supervisor",
                    format!("safety override: {mode} ({reason})"),
                    t,
                );
            }
            // Evaluation only: the live view shows what the runtime uses.
            Sample::ObjectTruth(_) => {}
            Sample::VlmRequest(m) => {
                let t = self.clock.unix_ns(stamp_of(&m.header));
                let text = format!(
                    "request {}: {:?} (camera frame {}); context {}",
                    m.request_id,
                    m.instruction.as_str().unwrap_or(""),
                    m.camera_seq,
                    m.context_json.as_str().unwrap_or("")
                );
                self.log(LogLevel::Info, "planner", text, t);
            }
            Sample::VlmReply(m) => {
                let t = self.clock.unix_ns(stamp_of(&m.header));
                let ok = m.status == ipc_schemas::status::OK;
                let status = ipc_schemas::Status::try_from(m.status).map_or("?", |s| s.name());
                let text = format!(
                    "reply {}: {status}, keyframe {:?} (index {}), task_complete {}, {:.1} ms (model {:.1} ms){}",
                    m.request_id,
                    m.keyframe.as_str().unwrap_or(""),
                    m.keyframe_index,
                    m.task_complete != 0,
                    m.latency_us as f64 / 1e3,
                    m.model_us as f64 / 1e3,
                    m.error
                        .as_str()
                        .filter(|e| !e.is_empty())
                        .map(|e| format!(": {e}"))
                        .unwrap_or_default()
                );
                let level = if ok {
                    LogLevel::Info
                } else {
                    LogLevel::Warning
                };
                self.log(level, "planner", text, t);
            }
        }
    }

    fn goal(&mut self, g: &Goal, stamp: u64) {
        let t = self.clock.unix_ns(stamp);
        let ts = kino_viz::timestamp(t);
        if g.goal_id != self.last_goal_id {
            self.last_goal_id = g.goal_id;
            if g.kind == ipc_schemas::goal_kind::LOCOMOTION {
                let yaw = ipc_schemas::geom::quat_yaw_of(&g.root_quat) as f32;
                self.path.push([g.root_pos[0], g.root_pos[1], yaw]);
            } else {
                self.path.clear();
            }
            let path = kino_viz::path_entity(&self.path, ts);
            self.put(
                MARKERS,
                &kino_viz::scene_update(vec![path]),
                t,
                Some("path"),
            );
            let kind = if g.kind == ipc_schemas::goal_kind::LOCOMOTION {
                "locomotion"
            } else {
                "keyframe"
            };
            self.log(
                LogLevel::Info,
                "goal",
                format!(
                    "goal {} ({kind}, library index {}) at ({:.2}, {:.2}), {:.1} s",
                    g.goal_id, g.library_index, g.root_pos[0], g.root_pos[1], g.duration_s
                ),
                t,
            );
        }
        let e = kino_viz::goal_entity(g, self.object_half, ts);
        self.put(MARKERS, &kino_viz::scene_update(vec![e]), t, Some("goal"));
        if let Some(tfs) = self.ghost.transforms(g.root_pos, g.root_quat, &g.q, ts) {
            self.put(GOAL_TF, &tfs, t, Some("ghost"));
        }
    }

    fn status(&mut self, m: &ControlStatus, stamp: u64, mono: u64) {
        let t = self.clock.unix_ns(stamp);
        let mode = ControlMode::from_u32(m.mode).map_or("unknown", ControlMode::name);
        let reason = ModeReason::try_from(m.mode_reason).map_or("unknown", |r| r.name());
        if self.last_mode != Some((m.mode, m.mode_reason)) {
            self.last_mode = Some((m.mode, m.mode_reason));
            let why =
                ModeReason::try_from(m.mode_reason).map_or("unknown reason", |r| r.describe());
            self.log(LogLevel::Info, "control", format!("mode {mode}: {why}"), t);
        }
        if !due(&mut self.last[STATUS], mono, self.rates.status_hz) {
            return;
        }
        let v = serde_json::json!({
            "mode": mode, "mode_reason": reason, "goal_id": m.goal_id,
            "root_err_m": m.root_err_m, "joint_rmse_rad": m.joint_rmse_rad, "object_err_m": m.object_err_m,
            "stationary": m.stationary != 0, "rt_ok": m.rt_ok != 0, "ticks": m.ticks, "overruns": m.overruns,
            "skipped_ticks": m.skipped_ticks, "loop_allocations": m.loop_allocations,
            "safety_interventions": m.safety_interventions, "wake_p99_us": m.wake_p99_us,
            "compute_p99_us": m.compute_p99_us,
        });
        self.put_json(STATUS, &v, t, Some("status"));
    }
}
