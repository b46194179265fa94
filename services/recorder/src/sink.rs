//! The MCAP side of the recorder: one file, its channels, and the conversion of each bus sample into the
//! channels a person looks at (JSON per topic, FK frame transforms, goal/object markers, images) plus the packed
//! copy replay uses.

use crate::codec::{self, json_str, Field};
use crate::foxglove;
use ipc_schemas::{
    CameraFrame, ControlStatus, Goal, JointCommand, ObjectState, PlannerLog, RobotState,
    SafetyOverride, Topic, VlmReply, VlmRequest,
};
use kino_viz::foxglove::messages::{FrameTransforms, RawImage, SceneUpdate};
use kino_viz::RobotView;
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;
use std::io::{Seek, Write};

/// The publish–subscribe topics the recorder subscribes to, in a fixed order (index = position).
pub const RECORDED: [Topic; 11] = [
    Topic::RobotState,
    Topic::ObjectState,
    Topic::JointCommand,
    Topic::Goal,
    Topic::ControlStatus,
    Topic::Camera,
    Topic::PlannerLog,
    Topic::SafetyOverride,
    Topic::VlmRequest,
    Topic::VlmReply,
    Topic::ObjectTruth,
];

/// A periodic stream (robot state, commands, object state, control status, camera frames), as opposed to an event
/// topic whose every sample matters (goals, planner log, safety overrides, VLM traffic).
pub fn is_stream(t: Topic) -> bool {
    matches!(
        t,
        Topic::RobotState
            | Topic::ObjectState
            | Topic::JointCommand
            | Topic::ControlStatus
            | Topic::Camera
            | Topic::ObjectTruth
    )
}

/// Index of a recorded topic in [`RECORDED`].
pub fn topic_index(t: Topic) -> Option<usize> {
    RECORDED.iter().position(|x| *x == t)
}

/// Channel metadata key naming the bus topic of a packed channel.
pub const META_TOPIC: &str = "kino.topic";
/// Channel metadata key with the iceoryx2 type name of the message.
pub const META_TYPE: &str = "kino.type_name";
/// Channel metadata key with the Python `struct` format of the packed bytes.
pub const META_FORMAT: &str = "kino.struct_format";
/// Topic prefix of the packed channels.
pub const RAW_PREFIX: &str = "/raw/";

/// One sample taken off the bus (the off-loop readers' type, shared with the live view).
pub use kino_bus::tap::Sample;

/// The recorder's topic of a sample.
pub fn topic(s: &Sample) -> Topic {
    match s {
        Sample::RobotState(_) => Topic::RobotState,
        Sample::ObjectState(_) => Topic::ObjectState,
        Sample::JointCommand(_) => Topic::JointCommand,
        Sample::Goal(_) => Topic::Goal,
        Sample::ControlStatus(_) => Topic::ControlStatus,
        Sample::Camera(_) => Topic::Camera,
        Sample::PlannerLog(_) => Topic::PlannerLog,
        Sample::SafetyOverride(_) => Topic::SafetyOverride,
        Sample::VlmRequest(_) => Topic::VlmRequest,
        Sample::VlmReply(_) => Topic::VlmReply,
        Sample::ObjectTruth(_) => Topic::ObjectTruth,
    }
}

/// The packed bytes (camera frames have no packed form: they are recorded as images only).
pub fn packed(s: &Sample) -> Option<Vec<u8>> {
    Some(match s {
        Sample::RobotState(m) => codec::encode(m),
        Sample::ObjectState(m) => codec::encode(m),
        Sample::JointCommand(m) => codec::encode(m),
        Sample::Goal(m) => codec::encode(m),
        Sample::ControlStatus(m) => codec::encode(m),
        Sample::Camera(_) => return None,
        Sample::PlannerLog(m) => codec::encode(m.as_ref()),
        Sample::SafetyOverride(m) => codec::encode(m),
        Sample::VlmRequest(m) => codec::encode(m.as_ref()),
        Sample::VlmReply(m) => codec::encode(m.as_ref()),
        Sample::ObjectTruth(m) => codec::encode(m),
    })
}

/// Decodes the packed bytes of a message of `topic`.
pub fn from_packed(topic: Topic, bytes: &[u8]) -> Result<Sample, codec::CodecError> {
    Ok(match topic {
        Topic::RobotState => Sample::RobotState(codec::decode(bytes)?),
        Topic::ObjectState => Sample::ObjectState(codec::decode(bytes)?),
        Topic::JointCommand => Sample::JointCommand(codec::decode(bytes)?),
        Topic::Goal => Sample::Goal(codec::decode(bytes)?),
        Topic::ControlStatus => Sample::ControlStatus(codec::decode(bytes)?),
        Topic::PlannerLog => Sample::PlannerLog(Box::new(codec::decode(bytes)?)),
        Topic::SafetyOverride => Sample::SafetyOverride(codec::decode(bytes)?),
        Topic::VlmRequest => Sample::VlmRequest(Box::new(codec::decode(bytes)?)),
        Topic::VlmReply => Sample::VlmReply(Box::new(codec::decode(bytes)?)),
        Topic::ObjectTruth => Sample::ObjectTruth(codec::decode(bytes)?),
        other => return Err(codec::CodecError::Unsupported(other.name())),
    })
}

/// Rates of the derived channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DerivedRates {
    /// FK frame transforms (`/tf`), Hz; 0 = none.
    pub tf_hz: f64,
    /// Goal and object markers (`/markers`), Hz per entity.
    pub markers_hz: f64,
    /// Camera images per camera (`/camera/image`, the head camera's `/camera/head/image`), Hz; frames a VLM
    /// request refers to are always written.
    pub camera_hz: f64,
}

impl Default for DerivedRates {
    fn default() -> Self {
        Self {
            tf_hz: 50.0,
            markers_hz: 10.0,
            camera_hz: 2.0,
        }
    }
}

/// Per-topic counters the recorder reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TopicCounts {
    /// Samples taken off the bus.
    pub received: u64,
    /// Samples the bus overwrote before the recorder saw them (gaps in `header.seq`).
    pub missed: u64,
    /// Samples dropped because the writer's queue was full.
    pub queue_drops: u64,
}

/// Channel ids of one topic.
#[derive(Debug, Clone, Copy, Default)]
struct TopicChannels {
    json: u16,
    raw: u16,
}

/// How many frames a VLM request can refer back to.
const CAMERA_RING: usize = 8;

/// Writes samples into an MCAP file.
pub struct Sink<W: Write + Seek> {
    w: mcap::Writer<W>,
    topics: [TopicChannels; RECORDED.len()],
    tf: u16,
    markers: u16,
    camera: u16,
    head_camera: u16,
    vlm_image: u16,
    vlm_latency: u16,
    stats: u16,
    rates: DerivedRates,
    /// FK of the G1 into the SDK's `FrameTransforms`.
    view: RobotView,
    /// Half-extents of the object last seen (the goal marker draws the held object at that size).
    object_half: Option<[f32; 3]>,
    last_tf: Option<u64>,
    last_goal_marker: Option<u64>,
    last_object_marker: Option<u64>,
    last_camera: Option<u64>,
    last_head_camera: Option<u64>,
    camera_ring: VecDeque<Box<CameraFrame>>,
    text: String,
    wrapped: Vec<u8>,
    /// Protobuf bytes of the derived (Foxglove) channels.
    proto: Vec<u8>,
    /// Messages written, per channel kind: all channels together.
    pub messages: u64,
    /// Uncompressed message bytes written.
    pub payload_bytes: u64,
    derived_seq: u32,
}

/// Options of the MCAP file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FileOptions {
    pub compression: Compression,
    /// Target uncompressed chunk size, bytes.
    pub chunk_size: u64,
}

/// Chunk compression.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
pub enum Compression {
    Zstd,
    Lz4,
    None,
}

impl Default for FileOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_size: 1 << 20,
        }
    }
}

impl<W: Write + Seek> Sink<W> {
    /// Starts an MCAP file on `w` and declares every channel. `run_info` goes into a `kino.recording` metadata
    /// record.
    pub fn new(
        w: W,
        opts: FileOptions,
        rates: DerivedRates,
        run_info: BTreeMap<String, String>,
    ) -> mcap::McapResult<Self> {
        let compression = match opts.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let mut w = mcap::WriteOptions::new()
            .profile("")
            .library(format!(
                "kino_recorder/{} ({})",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(compression)
            .chunk_size(Some(opts.chunk_size))
            // Zero = compress in the writer thread itself: one thread, with the recorder's affinity and nice.
            .compression_threads(0)
            .create(w)?;
        w.write_metadata(&Metadata {
            name: "kino.recording".into(),
            metadata: run_info,
        })?;

        let packed_schema = w.add_schema(
            foxglove::PACKED_SCHEMA_NAME,
            "protobuf",
            &foxglove::packed_descriptor_set(),
        )?;
        let mut topics = [TopicChannels::default(); RECORDED.len()];
        for (i, t) in RECORDED.iter().enumerate() {
            let Some((title, schema, type_name, fmt)) = topic_schema(*t) else {
                continue;
            };
            let sid = w.add_schema(
                &title,
                "jsonschema",
                serde_json::to_string(&schema).unwrap().as_bytes(),
            )?;
            let mut meta = BTreeMap::new();
            meta.insert(META_TOPIC.to_string(), t.name().to_string());
            topics[i].json = w.add_channel(sid, &format!("/{}", t.name()), "json", &meta)?;
            meta.insert(META_TYPE.to_string(), type_name.to_string());
            meta.insert(META_FORMAT.to_string(), fmt);
            topics[i].raw = w.add_channel(
                packed_schema,
                &format!("{RAW_PREFIX}{}", t.name()),
                "protobuf",
                &meta,
            )?;
        }
        let json_schema =
            |w: &mut mcap::Writer<W>, v: serde_json::Value| -> mcap::McapResult<u16> {
                let name = v["title"].as_str().unwrap_or("").to_string();
                w.add_schema(
                    &name,
                    "jsonschema",
                    serde_json::to_string(&v).unwrap().as_bytes(),
                )
            };
        // The channels a person looks at carry the Foxglove SDK's well-known types, with the SDK's own protobuf
        // schemas (FileDescriptorSets), written into this crash-safe writer like every other channel.
        let sdk_schema = |w: &mut mcap::Writer<W>, s: kino_viz::foxglove::Schema| {
            w.add_schema(&s.name, &s.encoding, &s.data)
        };
        let none = BTreeMap::new();
        let s = sdk_schema(&mut w, kino_viz::schema_of::<FrameTransforms>())?;
        let tf = w.add_channel(s, "/tf", "protobuf", &none)?;
        let s = sdk_schema(&mut w, kino_viz::schema_of::<SceneUpdate>())?;
        let markers = w.add_channel(s, "/markers", "protobuf", &none)?;
        let s = sdk_schema(&mut w, kino_viz::schema_of::<RawImage>())?;
        let camera = w.add_channel(s, "/camera/image", "protobuf", &none)?;
        let head_camera = w.add_channel(s, "/camera/head/image", "protobuf", &none)?;
        let vlm_image = w.add_channel(s, "/vlm/image", "protobuf", &none)?;
        let s = json_schema(&mut w, latency_schema())?;
        let vlm_latency = w.add_channel(s, "/vlm/latency", "json", &none)?;
        let s = json_schema(&mut w, stats_schema())?;
        let stats = w.add_channel(s, "/recorder/stats", "json", &none)?;

        Ok(Self {
            w,
            topics,
            tf,
            markers,
            camera,
            head_camera,
            vlm_image,
            vlm_latency,
            stats,
            rates,
            view: RobotView::g1(""),
            object_half: None,
            last_tf: None,
            last_goal_marker: None,
            last_object_marker: None,
            last_camera: None,
            last_head_camera: None,
            camera_ring: VecDeque::with_capacity(CAMERA_RING),
            text: String::with_capacity(8192),
            wrapped: Vec::with_capacity(1024),
            proto: Vec::with_capacity(8192),
            messages: 0,
            payload_bytes: 0,
            derived_seq: 0,
        })
    }

    fn put(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> mcap::McapResult<()> {
        self.messages += 1;
        self.payload_bytes += data.len() as u64;
        self.w.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence,
                log_time,
                publish_time: log_time,
            },
            data,
        )
    }

    fn put_text(&mut self, channel_id: u16, sequence: u32, log_time: u64) -> mcap::McapResult<()> {
        let text = std::mem::take(&mut self.text);
        let r = self.put(channel_id, sequence, log_time, text.as_bytes());
        self.text = text;
        r
    }

    /// Encodes a Foxglove SDK message and writes it on `channel_id`.
    fn put_proto<T: kino_viz::foxglove::Encode>(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        m: &T,
    ) -> mcap::McapResult<()> {
        let mut buf = std::mem::take(&mut self.proto);
        kino_viz::encode(m, &mut buf);
        let r = self.put(channel_id, sequence, log_time, &buf);
        self.proto = buf;
        r
    }

    fn next_derived_seq(&mut self) -> u32 {
        self.derived_seq = self.derived_seq.wrapping_add(1);
        self.derived_seq
    }

    /// Writes one bus sample and whatever derived messages are due. `recv_ns` stands in for an unstamped header.
    pub fn write_sample(&mut self, s: &Sample, recv_ns: u64) -> mcap::McapResult<()> {
        let h = *s.header();
        let t = if h.stamp_ns != 0 { h.stamp_ns } else { recv_ns };
        let seq = h.seq as u32;
        let idx = topic_index(topic(s)).expect("every sample's topic is recorded");
        if let Some(packed) = packed(s) {
            let mut wrapped = std::mem::take(&mut self.wrapped);
            foxglove::packed_message(&packed, &mut wrapped);
            let r = self.put(self.topics[idx].raw, seq, t, &wrapped);
            self.wrapped = wrapped;
            r?;
        }
        self.text.clear();
        match s {
            Sample::RobotState(m) => m.json(&mut self.text),
            Sample::ObjectState(m) => m.json(&mut self.text),
            Sample::JointCommand(m) => m.json(&mut self.text),
            Sample::Goal(m) => m.json(&mut self.text),
            Sample::ControlStatus(m) => m.json(&mut self.text),
            Sample::Camera(_) => {}
            Sample::PlannerLog(m) => planner_log_json(m, &mut self.text),
            Sample::SafetyOverride(m) => m.json(&mut self.text),
            Sample::VlmRequest(m) => m.json(&mut self.text),
            Sample::VlmReply(m) => m.json(&mut self.text),
            Sample::ObjectTruth(m) => m.json(&mut self.text),
        }
        if !self.text.is_empty() {
            self.put_text(self.topics[idx].json, seq, t)?;
        }
        match s {
            // The guards decide (and note) whether a derived message is due.
            Sample::RobotState(m) if kino_viz::due(&mut self.last_tf, t, self.rates.tf_hz) => {
                self.write_tf(m, t)?;
            }
            Sample::Goal(m)
                if kino_viz::due(&mut self.last_goal_marker, t, self.rates.markers_hz) =>
            {
                let e = kino_viz::goal_entity(m, self.object_half, kino_viz::timestamp(t));
                let seq = self.next_derived_seq();
                self.put_proto(self.markers, seq, t, &kino_viz::scene_update(vec![e]))?;
            }
            Sample::ObjectState(m) => {
                self.object_half = Some(m.half_extents);
                if kino_viz::due(&mut self.last_object_marker, t, self.rates.markers_hz) {
                    let e = kino_viz::object_entity(m, kino_viz::timestamp(t));
                    let seq = self.next_derived_seq();
                    self.put_proto(self.markers, seq, t, &kino_viz::scene_update(vec![e]))?;
                }
            }
            Sample::Camera(frame) => {
                // The head camera's image is in the description's site frame, which /tf carries; the
                // third-person view has its own.
                let head = frame.camera == ipc_schemas::camera_id::HEAD;
                let (last, channel, frame_id) = if head {
                    (&mut self.last_head_camera, self.head_camera, "d435_link")
                } else {
                    (&mut self.last_camera, self.camera, "camera")
                };
                if kino_viz::due(last, t, self.rates.camera_hz) {
                    let img = kino_viz::raw_image(
                        kino_viz::timestamp(t),
                        frame_id,
                        frame.width,
                        frame.height,
                        frame.pixels(),
                    );
                    self.put_proto(channel, seq, t, &img)?;
                }
                // The planner is shown the third-person view: only its frames can be a request's image.
                if !head {
                    if self.camera_ring.len() == CAMERA_RING {
                        self.camera_ring.pop_front();
                    }
                    self.camera_ring.push_back(frame.clone());
                }
            }
            Sample::VlmRequest(m) if m.camera_seq != 0 => {
                // The image the planner was shown, next to its request.
                if let Some(f) = self
                    .camera_ring
                    .iter()
                    .find(|f| f.header.seq == m.camera_seq)
                {
                    let img = kino_viz::raw_image(
                        kino_viz::timestamp(t),
                        "camera",
                        f.width,
                        f.height,
                        f.pixels(),
                    );
                    self.put_proto(self.vlm_image, seq, t, &img)?;
                }
            }
            Sample::VlmReply(m) => {
                self.text.clear();
                let _ = write!(
                    self.text,
                    "{{\"request_id\":{},\"status\":{},\"latency_ms\":{},\"model_ms\":{},\"keyframe\":",
                    m.request_id,
                    m.status,
                    m.latency_us as f64 / 1e3,
                    m.model_us as f64 / 1e3
                );
                match m.keyframe.as_str() {
                    Some(k) => json_str(k, &mut self.text),
                    None => self.text.push_str("null"),
                }
                self.text.push('}');
                self.put_text(self.vlm_latency, seq, t)?;
            }
            _ => {}
        }
        Ok(())
    }

    /// FK of the G1 at this state: world → root from the state estimate, then every body in its parent and every
    /// site in its body (a non-finite state cannot be drawn; its JSON channel still shows it).
    fn write_tf(&mut self, m: &RobotState, t: u64) -> mcap::McapResult<()> {
        let Some(tfs) = self
            .view
            .transforms(m.root_pos, m.root_quat, &m.q, kino_viz::timestamp(t))
        else {
            return Ok(());
        };
        let seq = self.next_derived_seq();
        self.put_proto(self.tf, seq, t, &tfs)
    }

    /// Writes the recorder's own counters (`/recorder/stats`).
    pub fn write_stats(
        &mut self,
        t: u64,
        counts: &[TopicCounts; RECORDED.len()],
        queue_len: usize,
    ) -> mcap::McapResult<()> {
        self.text.clear();
        self.text.push_str("{\"timestamp\":");
        foxglove::time_json(t, &mut self.text);
        let _ = write!(
            self.text,
            ",\"queue_len\":{queue_len},\"messages\":{},\"topics\":[",
            self.messages
        );
        for (i, c) in counts.iter().enumerate() {
            if i > 0 {
                self.text.push(',');
            }
            let _ = write!(
                self.text,
                "{{\"topic\":\"{}\",\"received\":{},\"missed\":{},\"queue_drops\":{}}}",
                RECORDED[i].name(),
                c.received,
                c.missed,
                c.queue_drops
            );
        }
        self.text.push_str("]}");
        let seq = self.next_derived_seq();
        self.put_text(self.stats, seq, t)
    }

    /// Closes the current chunk and flushes it to the file: after this, a crash loses nothing written so far.
    pub fn flush(&mut self) -> mcap::McapResult<()> {
        self.w.flush()
    }

    /// Writes the summary section and returns the underlying writer.
    pub fn finish(mut self) -> mcap::McapResult<W> {
        self.w.finish()?;
        Ok(self.w.into_inner())
    }
}

/// Planner records are JSON already: written as `{header, record}` with the record embedded as JSON (or as
/// `text` when it does not parse), so Foxglove shows its fields.
fn planner_log_json(m: &PlannerLog, out: &mut String) {
    out.push_str("{\"header\":");
    m.header.json(out);
    match m.json.as_str() {
        Some(s) if serde_json::from_str::<serde::de::IgnoredAny>(s).is_ok() => {
            out.push_str(",\"record\":");
            out.push_str(s);
        }
        Some(s) => {
            out.push_str(",\"record\":null,\"text\":");
            json_str(s, out);
        }
        None => out.push_str(",\"record\":null,\"text\":null"),
    }
    out.push('}');
}

fn latency_schema() -> serde_json::Value {
    serde_json::json!({"title": "kino.VlmLatency", "type": "object", "properties": {
        "request_id": {"type": "integer"}, "status": {"type": "integer"},
        "latency_ms": {"type": "number"}, "model_ms": {"type": "number"},
        "keyframe": {"type": ["string", "null"]}}})
}

fn stats_schema() -> serde_json::Value {
    serde_json::json!({"title": "kino.RecorderStats", "type": "object", "properties": {
        "timestamp": {"type": "object"}, "queue_len": {"type": "integer"}, "messages": {"type": "integer"},
        "topics": {"type": "array", "items": {"type": "object", "properties": {
            "topic": {"type": "string"}, "received": {"type": "integer"}, "missed": {"type": "integer"},
            "queue_drops": {"type": "integer"}}}}}})
}

fn type_name<T: ipc_schemas::Message>() -> &'static str {
    // SAFETY: `type_name` only returns the name the derive attached; its safety contract concerns layouts,
    // which this call does not rely on.
    unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() }
}

fn schema_for<T: Field + ipc_schemas::Message>(
    title: &str,
) -> (String, serde_json::Value, &'static str, String) {
    (
        title.to_string(),
        codec::json_schema::<T>(title),
        type_name::<T>(),
        codec::struct_format::<T>(),
    )
}

/// Schema name, JSON Schema, type name and packed format of a topic's JSON channel (`None` for the camera, which
/// is recorded as images).
fn topic_schema(t: Topic) -> Option<(String, serde_json::Value, &'static str, String)> {
    Some(match t {
        Topic::RobotState => schema_for::<RobotState>("kino.RobotState"),
        Topic::ObjectState | Topic::ObjectTruth => schema_for::<ObjectState>("kino.ObjectState"),
        Topic::JointCommand => schema_for::<JointCommand>("kino.JointCommand"),
        Topic::Goal => schema_for::<Goal>("kino.Goal"),
        Topic::ControlStatus => schema_for::<ControlStatus>("kino.ControlStatus"),
        Topic::PlannerLog => {
            let (n, _, ty, f) = schema_for::<PlannerLog>("kino.PlannerLog");
            let schema = serde_json::json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
                "title": "kino.PlannerLog", "type": "object", "properties": {
                "header": ipc_schemas::Header::schema(), "record": {}, "text": {"type": ["string", "null"]}}});
            (n, schema, ty, f)
        }
        Topic::SafetyOverride => schema_for::<SafetyOverride>("kino.SafetyOverride"),
        Topic::VlmRequest => schema_for::<VlmRequest>("kino.VlmRequest"),
        Topic::VlmReply => schema_for::<VlmReply>("kino.VlmReply"),
        _ => return None,
    })
}
