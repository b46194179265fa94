//! A thin typed layer over iceoryx2 (pinned at 0.10.0) for KINO-RT.
//!
//! - Every node lives under a configurable **root**: service names are `kino/<root>/v<schema>/<topic>`, so two robots
//!   or two test runs on one machine never share a service, and binaries built against another schema version do
//!   not find each other's services (and iceoryx2 refuses a payload whose type name or layout differs).
//! - [`QosTable`] holds the one configuration of every topic. Every service the control loop touches must use
//!   **overwrite-oldest** overflow (iceoryx2 "safe overflow"): [`QosTable::validate`] refuses anything else, and
//!   [`Bus::publisher`] / [`Bus::subscriber`] re-check the configuration of the service they actually opened, so a
//!   service pre-created elsewhere with blocking overflow is refused at start-up with a message naming it.
//! - [`Subscriber::poll`] implements "latest sample": it keeps a copy of the newest value, so the caller never holds
//!   shared-memory samples across ticks.
//! - **Latest-value topics** (everything the control loop touches) are iceoryx2 **blackboards**: one entry per topic,
//!   written by a single writer with a lock-free store and read with a wait-free load. Measured reason: in iceoryx2
//!   0.10 every publish–subscribe `loan`/`send_copy` allocates a reference-counted sample handle (`Rc::new` in
//!   `ChunkMutSharedState::new`), which would put one heap allocation per tick into the loop, and publish/receive run
//!   `update_connections` (peers coming and going cost the caller). Blackboard reads and writes do neither. A value is
//!   "new" when its header sequence number changed; a reader may skip values (like a depth-1 queue) and counts the gap.
//! - Event streams (planner records, requests, camera frames) stay publish–subscribe with a bounded queue.
//!
//! - [`tap`]: every topic the off-loop readers (recorder, live view) take, through one set of readers.
//!
//! Facts about iceoryx2's behaviour are in `shared/notes/machine_and_crates.md` §4–6.

use core::marker::PhantomData;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeState;
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::reader::EntryHandle;
use iceoryx2::port::server::Server as IoxServer;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::port::writer::EntryHandleMut;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::blackboard::PortFactory as BlackboardFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as ReqRespFactory;

pub use ipc_schemas::{self as schemas, Message, Topic};

pub mod tap;

/// The iceoryx2 service flavour: inter-process, single-threaded ports (no internal locking across threads).
pub type Ipc = ipc::Service;

/// Errors of the bus layer; each names the service and what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("invalid bus root: {0}")]
    InvalidRoot(String),
    #[error("cannot create node {node:?}: {detail}")]
    Node { node: String, detail: String },
    #[error("invalid service name {0:?}")]
    ServiceName(String),
    #[error("cannot open service {service}: {detail}")]
    Open { service: String, detail: String },
    #[error(
        "service {service} is configured so that it could block the control loop: {detail}; every service the loop \
         touches must use overwrite-oldest (safe) overflow"
    )]
    BlockingConfiguration { service: String, detail: String },
    #[error("service {service} has an incompatible payload type (built against another schema?): {detail}")]
    IncompatibleTypes { service: String, detail: String },
    #[error("cannot create a port on {service}: {detail}")]
    Port { service: String, detail: String },
    #[error("sending on {service} failed: {detail}")]
    Send { service: String, detail: String },
    #[error("receiving on {service} failed: {detail}")]
    Receive { service: String, detail: String },
    #[error("no response on {service} within {timeout:?}")]
    Timeout { service: String, timeout: Duration },
}

/// Quality of service of one topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Qos {
    /// Overwrite the oldest sample when a subscriber's buffer is full (never block or fail the sender).
    pub safe_overflow: bool,
    /// Samples a late subscriber receives on connection (1 = the latest goal reaches a restarted control).
    pub history: usize,
    /// Subscriber buffer depth.
    pub buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
}

impl Qos {
    /// Latest-value channel: depth 1, overwrite oldest, history 1.
    pub const LATEST: Qos = Qos {
        safe_overflow: true,
        history: 1,
        buffer: 1,
        max_publishers: 4,
        max_subscribers: 12,
        max_nodes: 24,
    };
    /// Low-rate event stream (planner records, requests): a few samples deep so none is lost between polls.
    pub const STREAM: Qos = Qos {
        safe_overflow: true,
        history: 0,
        buffer: 16,
        max_publishers: 4,
        max_subscribers: 12,
        max_nodes: 24,
    };
    /// Goals: a queue, safe overflow, the last goal kept for a late subscriber. Not a latest-value blackboard like
    /// the loop's other topics: iceoryx2 0.10 marks a blackboard entry's single writer in shared memory and only
    /// that writer's drop clears the mark, so after the executive was killed with SIGKILL its restart could never
    /// write a goal again (`HandleAlreadyExists`) while control held the service open. A queue publisher left by a
    /// killed process is removed by the dead-node sweep. Control drains the queue each tick (at most `buffer`).
    pub const GOALS: Qos = Qos {
        safe_overflow: true,
        history: 1,
        buffer: 16,
        max_publishers: 4,
        max_subscribers: 12,
        max_nodes: 24,
    };
    /// Camera frames: large payload, one deep per camera. Two cameras (third-person and head) share the topic; at
    /// depth 1 a head frame published right after a third-person one overwrote it before a slower subscriber polled,
    /// so the VLM gateway (which keeps only the third-person camera) or the recorder could miss it.
    pub const CAMERA: Qos = Qos {
        safe_overflow: true,
        history: 2,
        buffer: 2,
        max_publishers: 2,
        max_subscribers: 6,
        max_nodes: 24,
    };
}

/// The QoS of every topic. One table, used by the supervisor to pre-create services and by every process to open
/// them, so they agree by construction.
#[derive(Debug, Clone, PartialEq)]
pub struct QosTable {
    entries: [(Topic, Qos); Topic::ALL.len()],
}

impl Default for QosTable {
    fn default() -> Self {
        let mut entries = [(Topic::RobotState, Qos::LATEST); Topic::ALL.len()];
        for (i, t) in Topic::ALL.into_iter().enumerate() {
            let qos = match t {
                Topic::RobotState
                | Topic::ObjectState
                | Topic::JointCommand
                | Topic::ControlStatus
                | Topic::SafetyOverride => Qos::LATEST,
                Topic::Goal => Qos::GOALS,
                Topic::Camera => Qos::CAMERA,
                Topic::PlannerLog
                | Topic::VlmRequest
                | Topic::VlmReply
                | Topic::Retarget
                | Topic::Path
                | Topic::GroundTruth
                | Topic::ObjectTruth => Qos::STREAM,
            };
            entries[i] = (t, qos);
        }
        Self { entries }
    }
}

impl QosTable {
    pub fn get(&self, topic: Topic) -> Qos {
        self.entries
            .iter()
            .find(|(t, _)| *t == topic)
            .map(|(_, q)| *q)
            .expect("every topic has an entry")
    }

    pub fn set(&mut self, topic: Topic, qos: Qos) {
        for e in self.entries.iter_mut() {
            if e.0 == topic {
                e.1 = qos;
            }
        }
    }

    /// Refuses any configuration that could block the control loop or cannot work at all.
    pub fn validate(&self, root: &str) -> Result<(), BusError> {
        for (topic, qos) in &self.entries {
            let service = ipc_schemas::service_name(root, *topic);
            if topic.touched_by_control_loop() && !qos.safe_overflow {
                return Err(BusError::BlockingConfiguration {
                    service,
                    detail: "safe_overflow = false (a full subscriber buffer would make the publisher retry)".into(),
                });
            }
            if qos.buffer == 0
                || qos.max_publishers == 0
                || qos.max_subscribers == 0
                || qos.max_nodes == 0
            {
                return Err(BusError::Open {
                    service,
                    detail:
                        "buffer, max_publishers, max_subscribers and max_nodes must be at least 1"
                            .into(),
                });
            }
            if qos.history > qos.buffer {
                return Err(BusError::Open {
                    service,
                    detail: format!("history {} exceeds buffer {}", qos.history, qos.buffer),
                });
            }
        }
        Ok(())
    }
}

/// A node on the bus under one root. The last node of a root to go removes what iceoryx2 leaves of it
/// ([`remove_root`]). Ports keep their node alive: drop a `Bus` after its ports (a struct holding both declares
/// the `Bus` last), or the root's files stay behind.
pub struct Bus {
    node: Node<Ipc>,
    root: String,
    qos: QosTable,
    source: u32,
    // Declared after `node`, so dropped after it: by then this node no longer counts as alive.
    _last_out: LastOut,
}

/// Removes a root's files when its last live node has gone.
struct LastOut(String);

impl Drop for LastOut {
    fn drop(&mut self) {
        let _ = remove_root(&self.0);
    }
}

impl Bus {
    /// Creates a node named `node_name` under `root` with the default QoS table. `source` is the header source id
    /// this process stamps on what it publishes ([`ipc_schemas::source`]).
    pub fn new(root: &str, node_name: &str, source: u32) -> Result<Self, BusError> {
        Self::with_qos(root, node_name, source, QosTable::default())
    }

    pub fn with_qos(
        root: &str,
        node_name: &str,
        source: u32,
        qos: QosTable,
    ) -> Result<Self, BusError> {
        ipc_schemas::validate_root(root).map_err(BusError::InvalidRoot)?;
        qos.validate(root)?;
        quiet_iceoryx_logs();
        let name = NodeName::new(node_name).map_err(|e| BusError::Node {
            node: node_name.into(),
            detail: format!("{e:?}"),
        })?;
        // Signals are the process's business (the supervisor and control handle SIGINT/SIGTERM themselves).
        let config = root_config(root)?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| BusError::Node {
                node: node_name.into(),
                detail: format!("{e:?}"),
            })?;
        restrict_root_files(root);
        Ok(Self {
            node,
            root: root.to_string(),
            qos,
            source,
            _last_out: LastOut(root.to_string()),
        })
    }

    pub fn root(&self) -> &str {
        &self.root
    }

    pub fn source(&self) -> u32 {
        self.source
    }

    pub fn qos(&self) -> &QosTable {
        &self.qos
    }

    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    pub fn service_name(&self, topic: Topic) -> String {
        ipc_schemas::service_name(&self.root, topic)
    }

    fn iox_name(&self, topic: Topic) -> Result<ServiceName, BusError> {
        let s = self.service_name(topic);
        ServiceName::new(&s).map_err(|_| BusError::ServiceName(s))
    }

    /// Opens (or creates, with the table's QoS) the publish–subscribe service of `T` and checks its configuration.
    pub fn pubsub_service<T: Message>(&self) -> Result<PubSubService<T>, BusError> {
        self.pubsub_service_for::<T>(T::TOPIC)
    }

    /// Like [`Bus::pubsub_service`] for a payload type carried on a topic other than its own (the VLM reply rides
    /// on its own topic, the path response on the path topic).
    pub fn pubsub_service_for<T: Copy + ZeroCopySend + core::fmt::Debug + 'static>(
        &self,
        topic: Topic,
    ) -> Result<PubSubService<T>, BusError> {
        let service = self.service_name(topic);
        let qos = self.qos.get(topic);
        let factory = self
            .node
            .service_builder(&self.iox_name(topic)?)
            .publish_subscribe::<T>()
            .enable_safe_overflow(qos.safe_overflow)
            .history_size(qos.history)
            .subscriber_max_buffer_size(qos.buffer)
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .open_or_create()
            .map_err(|e| open_error(&service, e))?;
        let cfg = factory.static_config();
        if topic.touched_by_control_loop() && !cfg.has_safe_overflow() {
            return Err(BusError::BlockingConfiguration {
                service,
                detail: "the existing service was created without safe overflow".into(),
            });
        }
        Ok(PubSubService {
            factory,
            topic,
            service,
            _t: PhantomData,
        })
    }

    /// A publisher of `T` on its topic (a blackboard writer for latest-value topics).
    pub fn publisher<T: Message + Default>(&self) -> Result<Publisher<T>, BusError> {
        if is_latest_value(T::TOPIC) {
            let bb = self.blackboard::<T>()?;
            return bb.publisher(self, self.source);
        }
        self.pubsub_service::<T>()?.publisher(self.source)
    }

    /// A latest-sample subscriber of `T` on its topic (a blackboard reader for latest-value topics).
    pub fn subscriber<T: Message + Default>(&self) -> Result<Subscriber<T>, BusError> {
        if is_latest_value(T::TOPIC) {
            return self.blackboard::<T>()?.subscriber();
        }
        self.pubsub_service::<T>()?.subscriber()
    }

    /// A subscriber that receives every value of `T` in order: on a latest-value topic a history reader (see
    /// [`Blackboard::history_subscriber`]), otherwise the queue subscriber.
    pub fn history_subscriber<T: Message + Default>(&self) -> Result<Subscriber<T>, BusError> {
        if is_latest_value(T::TOPIC) {
            return self.blackboard::<T>()?.history_subscriber();
        }
        self.pubsub_service::<T>()?.subscriber()
    }

    /// Opens (or creates) the blackboard of a latest-value topic.
    pub fn blackboard<T: Message + Default>(&self) -> Result<Blackboard<T>, BusError> {
        let topic = T::TOPIC;
        let service = self.service_name(topic);
        let qos = self.qos.get(topic);
        let name = self.iox_name(topic)?;
        let mut last = String::new();
        // Open, else create; two processes racing to create retry the open.
        for _ in 0..50 {
            match self
                .node
                .service_builder(&name)
                .blackboard_opener::<u64>()
                .max_readers(qos.max_subscribers)
                .max_nodes(qos.max_nodes)
                .open()
            {
                Ok(factory) => return Blackboard::checked(factory, service),
                Err(e) => last = format!("open: {e:?}"),
            }
            let mut creator = self
                .node
                .service_builder(&name)
                .blackboard_creator::<u64>()
                .max_readers(qos.max_subscribers)
                .max_nodes(qos.max_nodes)
                .add_with_default::<T>(0);
            for k in 1..=HISTORY {
                creator = creator.add_with_default::<T>(k);
            }
            match creator.create() {
                Ok(factory) => return Blackboard::checked(factory, service),
                Err(e) => last = format!("{last}; create: {e:?}"),
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Err(BusError::Open {
            service,
            detail: last,
        })
    }

    /// Opens (or creates) a request–response service.
    pub fn reqresp_service<Req, Resp>(
        &self,
        topic: Topic,
    ) -> Result<ReqRespService<Req, Resp>, BusError>
    where
        Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
        Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    {
        let service = self.service_name(topic);
        let qos = self.qos.get(topic);
        let factory = self
            .node
            .service_builder(&self.iox_name(topic)?)
            .request_response::<Req, Resp>()
            .enable_safe_overflow_for_requests(true)
            .enable_safe_overflow_for_responses(true)
            .max_active_requests_per_client(4)
            .max_response_buffer_size(4)
            .max_servers(2)
            .max_clients(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .open_or_create()
            .map_err(|e| BusError::Open {
                service: service.clone(),
                detail: format!("{e:?}"),
            })?;
        Ok(ReqRespService { factory, service })
    }

    /// A client of a request–response service.
    pub fn client<Req, Resp>(&self, topic: Topic) -> Result<Client<Req, Resp>, BusError>
    where
        Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
        Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    {
        let svc = self.reqresp_service::<Req, Resp>(topic)?;
        let client = svc
            .factory
            .client_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: svc.service.clone(),
                detail: format!("{e:?}"),
            })?;
        Ok(Client {
            _svc: svc.factory,
            client,
            service: svc.service,
        })
    }

    /// A server of a request–response service.
    pub fn server<Req, Resp>(&self, topic: Topic) -> Result<Server<Req, Resp>, BusError>
    where
        Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
        Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    {
        let svc = self.reqresp_service::<Req, Resp>(topic)?;
        let server = svc
            .factory
            .server_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: svc.service.clone(),
                detail: format!("{e:?}"),
            })?;
        Ok(Server {
            _svc: svc.factory,
            server,
            service: svc.service,
        })
    }

    /// Removes the resources of dead nodes (any root). Costs ~60 µs: never call it from the control loop.
    pub fn cleanup_dead_nodes(&self) -> (usize, usize) {
        let s = self.node.try_cleanup_dead_nodes();
        (s.cleanups as usize, s.failed_cleanups as usize)
    }
}

/// The iceoryx2 configuration of a bus root: the global configuration with a file prefix naming the root, so every
/// shared-memory segment, socket and node entry of a run carries its root (`iox2_kino_<root>_…`): runs are isolated
/// down to the files, and what a run leaves behind can be found by name.
pub fn root_config(root: &str) -> Result<Config, BusError> {
    ipc_schemas::validate_root(root).map_err(BusError::InvalidRoot)?;
    let mut config = Config::global_config().clone();
    let prefix = shm_prefix(root);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
        BusError::InvalidRoot(format!("{root:?} makes an invalid file prefix: {e:?}"))
    })?;
    Ok(config)
}

/// The file-name prefix of everything iceoryx2 creates for `root`.
pub fn shm_prefix(root: &str) -> String {
    format!("iox2_kino_{root}_")
}

/// Where iceoryx2 keeps the files of a root: POSIX shared memory (`/dev/shm` on Linux) and its root path
/// (`/tmp/iceoryx2`: service and node entries).
fn root_dirs(config: &Config) -> Vec<std::path::PathBuf> {
    let base = std::path::PathBuf::from(config.global.root_path().to_string());
    vec![
        std::path::PathBuf::from("/dev/shm"),
        base.join("services"),
        base.join("nodes"),
    ]
}

/// Files of `root` in iceoryx2's directories (name starts with the root's prefix).
pub fn root_files(root: &str) -> Vec<std::path::PathBuf> {
    let Ok(config) = root_config(root) else {
        return Vec::new();
    };
    let prefix = shm_prefix(root);
    let mut out = Vec::new();
    for dir in root_dirs(&config) {
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                out.push(e.path());
            }
        }
    }
    out
}

/// iceoryx2 0.10 creates one segment per root with access for everyone, by design (`.global_mgmt`: a node
/// counter shared between users, `enable_global_access` in `node/global_management_segment.rs`); its other
/// segments are owner-only. A deployment runs all its processes as one service user, so the root's files are
/// made owner-only once the node exists: another local user can then neither read nor write anything of it.
fn restrict_root_files(root: &str) {
    use std::os::unix::fs::PermissionsExt;
    for f in root_files(root) {
        let Ok(meta) = std::fs::metadata(&f) else {
            continue;
        };
        let mode = meta.permissions().mode();
        if meta.is_file() && mode & 0o077 != 0 {
            let _ = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(mode & 0o700));
        }
    }
}

/// What [`remove_root`] removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RootRemoval {
    /// Dead nodes whose resources were swept, and those that could not be.
    pub dead_nodes: usize,
    pub failed_nodes: usize,
    /// Files of the root removed after the sweep (the node counter segment, segments of ports whose process was
    /// killed).
    pub files: usize,
}

/// Removes everything iceoryx2 left of a finished root: the resources of its dead nodes, its node counter
/// segment, and any file that still carries its prefix. Does nothing (None) while a node of the root is alive.
/// Runs, tests and benchmarks each use their own root, so a finished one leaves nothing in `/dev/shm`.
pub fn remove_root(root: &str) -> Option<RootRemoval> {
    let config = root_config(root).ok()?;
    if node_census(root).0 > 0 {
        return None;
    }
    let (dead_nodes, failed_nodes) = sweep_dead_nodes(root);
    // A node that started in between would be alive now: leave the root to it.
    if node_census(root).0 > 0 {
        return None;
    }
    // SAFETY: iceoryx2 requires that no process uses the root while its global management segment is removed;
    // no node of this root is alive (checked just above), and a root belongs to one run.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) };
    let mut files = 0;
    for f in root_files(root) {
        let gone = if f.is_dir() {
            std::fs::remove_dir_all(&f)
        } else {
            std::fs::remove_file(&f)
        };
        files += usize::from(gone.is_ok());
    }
    Some(RootRemoval {
        dead_nodes,
        failed_nodes,
        files,
    })
}

/// Counts nodes by state (alive, dead) under a root.
pub fn node_census(root: &str) -> (usize, usize) {
    let (mut alive, mut dead) = (0, 0);
    let Ok(config) = root_config(root) else {
        return (0, 0);
    };
    let _ = Node::<Ipc>::list(&config, |s| {
        match s {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    });
    (alive, dead)
}

/// Sweeps the dead nodes of a root and their stale resources; returns (cleaned, failed).
pub fn sweep_dead_nodes(root: &str) -> (usize, usize) {
    let (mut cleaned, mut failed) = (0, 0);
    let mut dead = Vec::new();
    let Ok(config) = root_config(root) else {
        return (0, 0);
    };
    let _ = Node::<Ipc>::list(&config, |s| {
        if let NodeState::Dead(view) = s {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(_) => cleaned += 1,
            Err(_) => failed += 1,
        }
    }
    (cleaned, failed)
}

fn quiet_iceoryx_logs() {
    // iceoryx2 warns on stderr about a missing config file and at each connection change; operators read our logs.
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let level = match std::env::var("KINO_IOX_LOG").as_deref() {
            Ok("trace") => LogLevel::Trace,
            Ok("debug") => LogLevel::Debug,
            Ok("info") => LogLevel::Info,
            Ok("warn") => LogLevel::Warn,
            _ => LogLevel::Error,
        };
        set_log_level(level);
    });
}

fn open_error(service: &str, e: impl core::fmt::Debug) -> BusError {
    let detail = format!("{e:?}");
    if detail.contains("IncompatibleTypes") {
        BusError::IncompatibleTypes {
            service: service.into(),
            detail,
        }
    } else if detail.contains("IncompatibleOverflowBehavior") {
        BusError::BlockingConfiguration {
            service: service.into(),
            detail,
        }
    } else {
        BusError::Open {
            service: service.into(),
            detail,
        }
    }
}

/// Whether `topic` is carried as a latest-value blackboard (see the crate docs for why).
pub fn is_latest_value(topic: Topic) -> bool {
    // Goals travel on a queue (see `Qos::GOALS`): their writer, the executive, may be killed and restarted.
    topic.touched_by_control_loop() && topic != Topic::Goal
}

/// Values a latest-value topic keeps besides the latest, for readers that must see every sample (the recorder):
/// the writer also stores sequence number `s` under key `1 + s % HISTORY`. 1024 values are 2 s at 500 Hz and
/// 0.2 s at ten times that — longer than the scheduling gaps measured on the development VM (≤ 130 ms).
pub const HISTORY: u64 = 1024;

type IoxReader = iceoryx2::port::reader::Reader<Ipc, u64>;

/// A latest-value topic's blackboard: key 0 holds the latest value, keys 1..=[`HISTORY`] the recent ones.
pub struct Blackboard<T: Message + Default> {
    factory: BlackboardFactory<Ipc, u64>,
    service: String,
    _t: PhantomData<T>,
}

impl<T: Message + Default> Blackboard<T> {
    fn checked(factory: BlackboardFactory<Ipc, u64>, service: String) -> Result<Self, BusError> {
        // The entry's value type is checked when a port opens it (a layout from another build is refused there).
        Ok(Self {
            factory,
            service,
            _t: PhantomData,
        })
    }

    pub fn name(&self) -> &str {
        &self.service
    }

    /// The single writer of this topic. A writer left by a killed process is cleaned up first.
    pub fn publisher(&self, bus: &Bus, source: u32) -> Result<Publisher<T>, BusError> {
        let mut last = String::new();
        for attempt in 0..3 {
            match self.factory.writer_builder().create() {
                Ok(writer) => {
                    let entry = writer.entry::<T>(&0).map_err(|e| self.type_err(e))?;
                    let history = (1..=HISTORY)
                        .map(|k| writer.entry::<T>(&k).map_err(|e| self.type_err(e)))
                        .collect::<Result<Vec<_>, _>>()?;
                    return Ok(Publisher {
                        inner: PubImpl::Latest {
                            entry,
                            history,
                            _writer: writer,
                        },
                        seq: 0,
                        source,
                        service: self.service.clone(),
                    });
                }
                Err(e) => {
                    last = format!("{e:?}");
                    if attempt < 2 {
                        bus.cleanup_dead_nodes();
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
            }
        }
        Err(BusError::Port {
            service: self.service.clone(),
            detail: format!("{last} (a latest-value topic has exactly one writer: is another process publishing it?)"),
        })
    }

    pub fn subscriber(&self) -> Result<Subscriber<T>, BusError> {
        let (reader, entry) = self.reader()?;
        Ok(Subscriber::new(
            SubImpl::Latest {
                entry,
                _reader: reader,
            },
            &self.service,
        ))
    }

    /// A reader that sees every value in order, starting with the oldest one still held, as long as it falls
    /// less than [`HISTORY`] values behind (what it missed beyond that counts in [`Subscriber::gaps`]). For the
    /// recorder; the control loop reads the latest value only.
    pub fn history_subscriber(&self) -> Result<Subscriber<T>, BusError> {
        let (reader, entry) = self.reader()?;
        let history = (1..=HISTORY)
            .map(|k| reader.entry::<T>(&k).map_err(|e| self.type_err(e)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Subscriber::new(
            SubImpl::History {
                entry,
                history,
                last: 0,
                _reader: reader,
            },
            &self.service,
        ))
    }

    /// A reader port and its handle of the latest value (key 0).
    fn reader(&self) -> Result<(IoxReader, EntryHandle<Ipc, u64, T>), BusError> {
        let reader = self
            .factory
            .reader_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })?;
        let entry = reader.entry::<T>(&0).map_err(|e| self.type_err(e))?;
        Ok((reader, entry))
    }

    fn type_err(&self, e: impl core::fmt::Debug) -> BusError {
        BusError::IncompatibleTypes {
            service: self.service.clone(),
            detail: format!(
                "{e:?}: the blackboard's entry does not hold {}",
                core::any::type_name::<T>()
            ),
        }
    }
}

// One value per port, built at start-up: boxing the larger variant would only add an indirection per publish.
#[allow(clippy::large_enum_variant)]
enum PubImpl<T: Message> {
    Queue(IoxPublisher<Ipc, T, ()>),
    Latest {
        entry: EntryHandleMut<Ipc, u64, T>,
        /// Keys 1..=HISTORY, created at start-up (publishing allocates nothing).
        history: Vec<EntryHandleMut<Ipc, u64, T>>,
        _writer: iceoryx2::port::writer::Writer<Ipc, u64>,
    },
}

#[allow(clippy::large_enum_variant)]
enum SubImpl<T: Message> {
    Queue(IoxSubscriber<Ipc, T, ()>),
    Latest {
        entry: EntryHandle<Ipc, u64, T>,
        _reader: IoxReader,
    },
    History {
        entry: EntryHandle<Ipc, u64, T>,
        history: Vec<EntryHandle<Ipc, u64, T>>,
        /// Sequence number of the last value returned (0: none yet).
        last: u64,
        _reader: IoxReader,
    },
}

/// A handle that keeps a publish–subscribe service alive (the supervisor holds one per topic).
pub struct PubSubService<T: Copy + ZeroCopySend + core::fmt::Debug + 'static> {
    factory: PubSubFactory<Ipc, T, ()>,
    topic: Topic,
    service: String,
    _t: PhantomData<T>,
}

impl<T: Copy + ZeroCopySend + core::fmt::Debug + 'static> PubSubService<T> {
    pub fn name(&self) -> &str {
        &self.service
    }

    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// Whether the service overwrites the oldest sample instead of blocking.
    pub fn has_safe_overflow(&self) -> bool {
        self.factory.static_config().has_safe_overflow()
    }

    pub fn number_of_publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    pub fn number_of_subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// A raw publisher (no header stamping): for payloads without a [`Message`] header and for benchmarks.
    pub fn raw_publisher(&self) -> Result<IoxPublisher<Ipc, T, ()>, BusError> {
        self.factory
            .publisher_builder()
            // Never wait for a slow subscriber: drop to the overwrite-oldest behaviour of the service.
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| BusError::Port {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })
    }

    pub fn raw_subscriber(&self) -> Result<IoxSubscriber<Ipc, T, ()>, BusError> {
        self.factory
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })
    }
}

impl<T: Message> PubSubService<T> {
    pub fn publisher(&self, source: u32) -> Result<Publisher<T>, BusError> {
        Ok(Publisher {
            inner: PubImpl::Queue(self.raw_publisher()?),
            seq: 0,
            source,
            service: self.service.clone(),
        })
    }

    pub fn subscriber(&self) -> Result<Subscriber<T>, BusError> {
        Ok(Subscriber::new(
            SubImpl::Queue(self.raw_subscriber()?),
            &self.service,
        ))
    }
}

/// A typed publisher that stamps the header (sequence number, time, source) and writes into a loaned sample.
pub struct Publisher<T: Message> {
    inner: PubImpl<T>,
    seq: u64,
    source: u32,
    service: String,
}

impl<T: Message> Publisher<T> {
    /// Connects subscribers that appeared since the last send and hands them the topic's history (a queue topic's
    /// last value reaches a late subscriber only through its publisher). Publishers of queue topics with a
    /// history that may publish rarely (goals) call it in their loop; a no-op on latest-value topics.
    pub fn refresh(&mut self) {
        if let PubImpl::Queue(p) = &self.inner {
            use iceoryx2::port::update_connections::UpdateConnections;
            let _ = p.update_connections();
        }
    }

    /// Stamps `msg`'s header and sends it through a loaned shared-memory sample. Returns the number of receivers.
    /// Allocation-free.
    pub fn publish(&mut self, msg: &T) -> Result<usize, BusError> {
        self.seq += 1;
        let mut m = *msg;
        *m.header_mut() = ipc_schemas::Header::now(self.seq, self.source);
        self.publish_as_is(&m)
    }

    /// Sends `msg` exactly as given, header included (replaying a recording); this publisher's own sequence is
    /// left alone. On a latest-value topic the value also goes into the history under its own sequence number.
    pub fn publish_as_is(&mut self, msg: &T) -> Result<usize, BusError> {
        match &mut self.inner {
            PubImpl::Queue(p) => {
                let sample = match p.loan_uninit() {
                    Ok(s) => s,
                    Err(e) => return Err(send_err(&self.service, e)),
                };
                sample
                    .write_payload(*msg)
                    .send()
                    .map_err(|e| send_err(&self.service, e))
            }
            PubImpl::Latest { entry, history, .. } => {
                // History first: a reader that sees sequence number s as the latest finds s in the history.
                history[(msg.header().seq % HISTORY) as usize].update_with_copy(*msg);
                entry.update_with_copy(*msg);
                Ok(1)
            }
        }
    }

    /// Sequence number of the last published message.
    pub fn last_seq(&self) -> u64 {
        self.seq
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

#[cold]
fn send_err(service: &str, e: impl core::fmt::Debug) -> BusError {
    BusError::Send {
        service: service.into(),
        detail: format!("{e:?}"),
    }
}

/// A latest-sample subscriber: [`Subscriber::poll`] drains everything that arrived and keeps a copy of the newest.
pub struct Subscriber<T: Message> {
    inner: SubImpl<T>,
    latest: Option<T>,
    received: u64,
    errors: u64,
    gaps: u64,
    service: String,
}

impl<T: Message> Subscriber<T> {
    fn new(inner: SubImpl<T>, service: &str) -> Self {
        Self {
            inner,
            latest: None,
            received: 0,
            errors: 0,
            gaps: 0,
            service: service.to_string(),
        }
    }

    /// Drains the receive buffer; returns true when at least one new sample arrived. Never blocks, never allocates.
    /// A receive error (a peer's connection being torn down) counts in [`Subscriber::errors`] and leaves the latest
    /// sample unchanged: for the control loop, a missing update is handled by the age of its inputs.
    pub fn poll(&mut self) -> bool {
        if let SubImpl::Latest { .. } = self.inner {
            return self.poll_latest().is_some();
        }
        if let SubImpl::History { .. } = self.inner {
            let mut any = false;
            while self.next_in_history().is_some() {
                any = true;
            }
            return any;
        }
        let SubImpl::Queue(inner) = &self.inner else {
            return false;
        };
        let mut updated = false;
        loop {
            match inner.receive() {
                Ok(Some(sample)) => {
                    self.latest = Some(*sample.payload());
                    self.received += 1;
                    updated = true;
                }
                Ok(None) => break,
                Err(_) => {
                    self.errors += 1;
                    break;
                }
            }
        }
        updated
    }

    /// The next value of a history reader, in order; values overwritten before it got to them count as gaps.
    fn next_in_history(&mut self) -> Option<T> {
        let SubImpl::History {
            entry,
            history,
            last,
            ..
        } = &mut self.inner
        else {
            return None;
        };
        let head = entry.get().header().seq;
        if head == 0 {
            return None;
        }
        if head < *last {
            // The writer restarted (its sequence starts again at 1): follow it from its newest value.
            *last = 0;
        }
        if *last == 0 {
            // A new reader starts with the oldest value still held: what was published just before it started
            // (a recorder started beside its publishers) is not lost.
            *last = head.saturating_sub(HISTORY);
        }
        if head == *last {
            return None;
        }
        let mut want = *last + 1;
        if head - want >= HISTORY {
            self.gaps += head - HISTORY + 1 - want;
            want = head - HISTORY + 1;
        }
        loop {
            let v: T = *history[(want % HISTORY) as usize].get();
            let seq = v.header().seq;
            if seq == want {
                *last = want;
                self.latest = Some(v);
                self.received += 1;
                return Some(v);
            }
            // Overwritten by a later lap while we read: lost; try the next one.
            self.gaps += 1;
            *last = want;
            if want >= head {
                return None;
            }
            want += 1;
        }
    }

    /// A new blackboard value (header sequence number changed), counting skipped values.
    fn poll_latest(&mut self) -> Option<T> {
        let SubImpl::Latest { entry, .. } = &self.inner else {
            return None;
        };
        let v: T = *entry.get();
        let seq = v.header().seq;
        let last = self.latest.as_ref().map(|m| m.header().seq).unwrap_or(0);
        if seq == 0 || seq == last {
            return None;
        }
        if last != 0 && seq > last + 1 {
            self.gaps += seq - last - 1;
        }
        self.latest = Some(v);
        self.received += 1;
        Some(v)
    }

    /// Receives the next sample in order (for event streams where every message matters). On a latest-value
    /// topic it returns the newest value when it changed (intermediate values may be skipped: see [`Subscriber::gaps`]).
    // Not an Iterator: receiving is fallible and "nothing yet" is not the end of the stream.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Result<Option<T>, BusError> {
        if let SubImpl::Latest { .. } = self.inner {
            return Ok(self.poll_latest());
        }
        if let SubImpl::History { .. } = self.inner {
            return Ok(self.next_in_history());
        }
        let SubImpl::Queue(inner) = &self.inner else {
            return Ok(None);
        };
        match inner.receive() {
            Ok(Some(sample)) => {
                let v = *sample.payload();
                self.latest = Some(v);
                self.received += 1;
                Ok(Some(v))
            }
            Ok(None) => Ok(None),
            Err(e) => {
                self.errors += 1;
                Err(BusError::Receive {
                    service: self.service.clone(),
                    detail: format!("{e:?}"),
                })
            }
        }
    }

    /// The newest sample seen so far.
    pub fn latest(&self) -> Option<&T> {
        self.latest.as_ref()
    }

    /// Forgets the newest sample (e.g. after consuming a one-shot request).
    pub fn clear(&mut self) {
        self.latest = None;
    }

    /// Age of the newest sample at `now_ns` (CLOCK_MONOTONIC), or None when nothing was received.
    pub fn age_ns(&self, now_ns: u64) -> Option<u64> {
        self.latest
            .as_ref()
            .map(|m| now_ns.saturating_sub(m.header().stamp_ns))
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// Values skipped on a latest-value topic (sequence-number gaps between consecutive reads).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    pub fn service(&self) -> &str {
        &self.service
    }

    /// Waits (sleeping `poll_interval` between polls) until a sample satisfying `pred` arrives or `timeout` passes.
    /// For tests and non-real-time processes only.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        poll_interval: Duration,
        mut pred: impl FnMut(&T) -> bool,
    ) -> Option<T> {
        let deadline = Instant::now() + timeout;
        loop {
            while let Ok(Some(v)) = self.next() {
                if pred(&v) {
                    return Some(v);
                }
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(poll_interval);
        }
    }
}

/// A request–response service handle.
pub struct ReqRespService<Req, Resp>
where
    Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
{
    factory: ReqRespFactory<Ipc, Req, (), Resp, ()>,
    service: String,
}

impl<Req, Resp> ReqRespService<Req, Resp>
where
    Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
{
    pub fn name(&self) -> &str {
        &self.service
    }
}

/// Client side of a request–response service.
pub struct Client<Req, Resp>
where
    Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
{
    _svc: ReqRespFactory<Ipc, Req, (), Resp, ()>,
    client: IoxClient<Ipc, Req, (), Resp, ()>,
    service: String,
}

impl<Req, Resp> Client<Req, Resp>
where
    Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
{
    /// Sends `req` and waits up to `timeout` for the first response (polling every 200 µs). Not for the RT loop.
    ///
    /// A request no server holds any more — its server was killed (and swept by the supervisor) or went away
    /// without answering, or there was no server when it was sent — is sent again once a server is on the
    /// service: a planner restarted by the supervisor answers it, instead of the caller waiting out `timeout`.
    pub fn call(&self, req: &Req, timeout: Duration) -> Result<Resp, BusError> {
        let send = || {
            self.client.send_copy(*req).map_err(|e| BusError::Send {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })
        };
        let mut pending = send()?;
        let deadline = Instant::now() + timeout;
        let mut polls = 0u32;
        loop {
            // Checked every ~20 ms (shared memory reads only). A server sends its response before it lets go of
            // the request, so a disconnected request without a response has none coming.
            polls = polls.wrapping_add(1);
            if polls.is_multiple_of(100)
                && !pending.is_connected()
                && !pending.has_response()
                && self._svc.dynamic_config().number_of_servers() > 0
            {
                pending = send()?;
            }
            match pending.receive() {
                Ok(Some(resp)) => return Ok(*resp.payload()),
                Ok(None) => {}
                Err(e) => {
                    return Err(BusError::Receive {
                        service: self.service.clone(),
                        detail: format!("{e:?}"),
                    })
                }
            }
            if Instant::now() >= deadline {
                return Err(BusError::Timeout {
                    service: self.service.clone(),
                    timeout,
                });
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// Server side of a request–response service.
pub struct Server<Req, Resp>
where
    Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
{
    _svc: ReqRespFactory<Ipc, Req, (), Resp, ()>,
    server: IoxServer<Ipc, Req, (), Resp, ()>,
    service: String,
}

impl<Req, Resp> Server<Req, Resp>
where
    Req: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
    Resp: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static,
{
    /// Answers every pending request with `handle`; returns how many were served. Never blocks.
    pub fn serve_pending(&self, mut handle: impl FnMut(&Req) -> Resp) -> Result<usize, BusError> {
        let mut n = 0;
        loop {
            match self.server.receive() {
                Ok(Some(active)) => {
                    let resp = handle(active.payload());
                    // A client that went away is not the server's failure.
                    let _ = active.send_copy(resp);
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(BusError::Receive {
                        service: self.service.clone(),
                        detail: format!("{e:?}"),
                    })
                }
            }
        }
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Pre-created services of every topic, held by the supervisor for the lifetime of a run so that every process opens
/// the same configuration (and the control loop's services exist before it starts).
pub struct ServiceSet {
    _robot_state: Blackboard<schemas::RobotState>,
    _object_state: Blackboard<schemas::ObjectState>,
    _joint_command: Blackboard<schemas::JointCommand>,
    _goal: Blackboard<schemas::Goal>,
    _control_status: Blackboard<schemas::ControlStatus>,
    _camera: PubSubService<schemas::CameraFrame>,
    _planner_log: PubSubService<schemas::PlannerLog>,
    _safety: Blackboard<schemas::SafetyOverride>,
    _vlm_request: PubSubService<schemas::VlmRequest>,
    _vlm_reply: PubSubService<schemas::VlmReply>,
    _retarget: ReqRespService<schemas::RetargetRequest, schemas::RetargetResponse>,
    _path: ReqRespService<schemas::PathRequest, schemas::PathResponse>,
    names: Vec<String>,
}

impl ServiceSet {
    pub fn create(bus: &Bus) -> Result<Self, BusError> {
        let set = Self {
            _robot_state: bus.blackboard()?,
            _object_state: bus.blackboard()?,
            _joint_command: bus.blackboard()?,
            _goal: bus.blackboard()?,
            _control_status: bus.blackboard()?,
            _camera: bus.pubsub_service()?,
            _planner_log: bus.pubsub_service()?,
            _safety: bus.blackboard()?,
            _vlm_request: bus.pubsub_service()?,
            _vlm_reply: bus.pubsub_service()?,
            _retarget: bus.reqresp_service(Topic::Retarget)?,
            _path: bus.reqresp_service(Topic::Path)?,
            names: Topic::ALL.iter().map(|t| bus.service_name(*t)).collect(),
        };
        Ok(set)
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }
}
