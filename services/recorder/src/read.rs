//! Reading recordings back: inspection (topics, counts, rates, time range, gaps), recovery of a file cut short
//! by a crash, the packed bus messages for replay, and numeric series for plots.

use crate::foxglove;
use crate::sink::{Sample, META_TOPIC, RAW_PREFIX};
use ipc_schemas::Topic;
use mcap::records::MessageHeader;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Errors of reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not an MCAP file: {detail}")]
    NotMcap { path: PathBuf, detail: String },
    #[error("cannot write {path}: {detail}")]
    Write { path: PathBuf, detail: String },
    #[error("{path}: no channel {topic:?} (topics: {available})")]
    NoTopic {
        path: PathBuf,
        topic: String,
        available: String,
    },
    #[error("{path}: {detail}")]
    Decode { path: PathBuf, detail: String },
}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicReport {
    pub topic: String,
    pub schema: String,
    pub encoding: String,
    pub count: u64,
    /// Messages per second between the channel's first and last message.
    pub rate_hz: f64,
    pub first_s: f64,
    pub last_s: f64,
    /// Longest interval between consecutive messages, s.
    pub max_interval_s: f64,
    /// Intervals longer than 5× the median interval.
    pub gaps: u64,
    /// Missing sequence numbers (messages the recorder did not see), for channels with bus sequence numbers.
    pub seq_missing: u64,
}

/// The result of inspecting a recording.
#[derive(Debug, Clone, serde::Serialize)]
pub struct InspectReport {
    pub path: PathBuf,
    pub topics: Vec<TopicReport>,
    pub start_s: f64,
    pub end_s: f64,
    pub messages: u64,
    /// Whether the file ends with a summary section (a clean finish).
    pub has_summary: bool,
    /// Why reading stopped before the end (a truncated file), if it did.
    pub error: Option<String>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

fn read_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn check_magic(path: &Path, buf: &[u8]) -> Result<(), ReadError> {
    if !buf.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
            detail: "no MCAP magic at the start".into(),
        });
    }
    Ok(())
}

/// Metadata records outside chunks (read linearly, stopping at the first damaged record).
fn metadata_records(buf: &[u8]) -> BTreeMap<String, BTreeMap<String, String>> {
    let mut out = BTreeMap::new();
    let Ok(reader) =
        mcap::read::LinearReader::new_with_options(buf, mcap::read::Options::IgnoreEndMagic.into())
    else {
        return out;
    };
    for rec in reader {
        match rec {
            Ok(mcap::records::Record::Metadata(m)) => {
                out.insert(m.name.clone(), m.metadata.clone());
            }
            Ok(mcap::records::Record::DataEnd(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    out
}

/// Longest record a recording may hold, bytes. The recorder's chunks are 1 MiB and its largest message (a 640×480
/// RGB frame) is under 1 MiB; a length field beyond this is damage. mcap's `MessageStream` sets no limit, and a
/// record inside a compressed chunk claiming 2^40 bytes made it reserve and zero-fill that much.
pub const RECORD_LIMIT: usize = 64 << 20;

/// Every message the file holds up to its end or its first damaged record, with the reason it stopped early.
/// Chunks are decompressed as a stream (never to their declared size at once), and every record length is checked
/// against [`RECORD_LIMIT`] before its bytes are taken.
fn messages(buf: &[u8]) -> (Vec<mcap::Message<'static>>, Option<String>) {
    use mcap::records::Record;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    use std::borrow::Cow;
    use std::sync::Arc;
    let mut out = Vec::new();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut rest = buf;
    let mut schemas: HashMap<u16, Arc<mcap::Schema<'static>>> = HashMap::new();
    let mut channels: HashMap<u16, Arc<mcap::Channel<'static>>> = HashMap::new();
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => (opcode, data),
            Err(e) => return (out, Some(e.to_string())),
        };
        match mcap::parse_record(opcode, data) {
            Ok(Record::Schema { header, data }) => {
                let schema = mcap::Schema {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    data: Cow::Owned(data.into_owned()),
                };
                schemas.insert(header.id, Arc::new(schema));
            }
            Ok(Record::Channel(c)) => {
                let channel = mcap::Channel {
                    id: c.id,
                    topic: c.topic,
                    schema: schemas.get(&c.schema_id).cloned(),
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                };
                channels.insert(c.id, Arc::new(channel));
            }
            Ok(Record::Message { header, data }) => match channels.get(&header.channel_id) {
                Some(ch) => out.push(mcap::Message {
                    channel: ch.clone(),
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: Cow::Owned(data.into_owned()),
                }),
                None => {
                    let e = format!(
                        "a message on channel {} before that channel",
                        header.channel_id
                    );
                    return (out, Some(e));
                }
            },
            Ok(_) => {}
            Err(e) => return (out, Some(e.to_string())),
        }
    }
    (out, None)
}

/// A channel with the log times and sequence numbers of its messages.
type ChannelTimes = (std::sync::Arc<mcap::Channel<'static>>, Vec<u64>, Vec<u32>);

/// Inspects a recording (a truncated one too: everything up to the last complete chunk is reported).
pub fn inspect(path: &Path) -> Result<InspectReport, ReadError> {
    let buf = read_file(path)?;
    check_magic(path, &buf)?;
    let has_summary = matches!(mcap::Summary::read(&buf), Ok(Some(_)));
    let (msgs, error) = messages(&buf);
    let mut per: BTreeMap<u16, ChannelTimes> = BTreeMap::new();
    for m in &msgs {
        let e = per
            .entry(m.channel.id)
            .or_insert_with(|| (m.channel.clone(), Vec::new(), Vec::new()));
        e.1.push(m.log_time);
        e.2.push(m.sequence);
    }
    let mut topics = Vec::new();
    let (mut start, mut end) = (u64::MAX, 0u64);
    for (_, (ch, mut times, seqs)) in per {
        times.sort_unstable();
        let (first, last) = (times[0], *times.last().expect("non-empty"));
        start = start.min(first);
        end = end.max(last);
        let mut intervals: Vec<u64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let max_interval = intervals.iter().copied().max().unwrap_or(0);
        intervals.sort_unstable();
        let median = intervals.get(intervals.len() / 2).copied().unwrap_or(0);
        let gaps = if median > 0 {
            intervals
                .iter()
                .filter(|&&d| d > median.saturating_mul(5))
                .count() as u64
        } else {
            0
        };
        // Only bus channels carry the publisher's sequence numbers.
        let seq_missing = if ch.metadata.contains_key(META_TOPIC) {
            seqs.windows(2)
                .map(|w| {
                    // Damaged files may carry any sequence numbers: no overflow.
                    if w[1] > w[0].saturating_add(1) {
                        u64::from(w[1] - w[0] - 1)
                    } else {
                        0
                    }
                })
                .sum()
        } else {
            0
        };
        let span = (last - first) as f64 / 1e9;
        topics.push(TopicReport {
            topic: ch.topic.clone(),
            schema: ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            encoding: ch.message_encoding.clone(),
            count: times.len() as u64,
            rate_hz: if span > 0.0 {
                (times.len() - 1) as f64 / span
            } else {
                0.0
            },
            first_s: first as f64 / 1e9,
            last_s: last as f64 / 1e9,
            max_interval_s: max_interval as f64 / 1e9,
            gaps,
            seq_missing,
        });
    }
    topics.sort_by(|a, b| a.topic.cmp(&b.topic));
    if msgs.is_empty() {
        start = 0;
    }
    Ok(InspectReport {
        path: path.to_path_buf(),
        topics,
        start_s: start as f64 / 1e9,
        end_s: end as f64 / 1e9,
        messages: msgs.len() as u64,
        has_summary,
        error,
        metadata: metadata_records(&buf),
    })
}

/// What recovery wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RecoverReport {
    pub input: PathBuf,
    pub output: PathBuf,
    pub messages: u64,
    pub channels: usize,
    /// Why the input ended early (the damage that was cut off), if it did.
    pub input_error: Option<String>,
}

/// Rewrites everything readable in `input` (every message of every complete chunk) into a valid MCAP file with
/// a summary section at `output`.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, ReadError> {
    let buf = read_file(input)?;
    check_magic(input, &buf)?;
    let (msgs, input_error) = messages(&buf);
    let werr = |e: mcap::McapError| ReadError::Write {
        path: output.to_path_buf(),
        detail: e.to_string(),
    };
    let file = std::fs::File::create(output).map_err(|e| ReadError::Write {
        path: output.to_path_buf(),
        detail: e.to_string(),
    })?;
    let mut w = mcap::WriteOptions::new()
        .profile("")
        .library(format!(
            "kino_recorder/{} recover",
            env!("CARGO_PKG_VERSION")
        ))
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(std::io::BufWriter::new(file))
        .map_err(werr)?;
    for (name, metadata) in metadata_records(&buf) {
        w.write_metadata(&mcap::records::Metadata { name, metadata })
            .map_err(werr)?;
    }
    let mut ids: HashMap<u16, u16> = HashMap::new();
    for m in &msgs {
        let id = match ids.get(&m.channel.id) {
            Some(id) => *id,
            None => {
                let sid = match &m.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).map_err(werr)?,
                    None => 0,
                };
                let id = w
                    .add_channel(
                        sid,
                        &m.channel.topic,
                        &m.channel.message_encoding,
                        &m.channel.metadata,
                    )
                    .map_err(werr)?;
                ids.insert(m.channel.id, id);
                id
            }
        };
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )
        .map_err(werr)?;
    }
    w.finish().map_err(werr)?;
    drop(w);
    Ok(RecoverReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        messages: msgs.len() as u64,
        channels: ids.len(),
        input_error,
    })
}

/// A recorded bus message.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub log_time: u64,
    pub sample: Sample,
}

/// The packed bus messages of a recording in time order (stable: equal times keep their file order), optionally
/// only those of `topics`.
pub fn bus_messages(path: &Path, topics: Option<&[Topic]>) -> Result<Vec<Recorded>, ReadError> {
    let buf = read_file(path)?;
    check_magic(path, &buf)?;
    let (msgs, _) = messages(&buf);
    let mut out = Vec::new();
    for m in msgs {
        if !m.channel.topic.starts_with(RAW_PREFIX) {
            continue;
        }
        let Some(topic) = m
            .channel
            .metadata
            .get(META_TOPIC)
            .and_then(|n| Topic::from_name(n))
        else {
            continue;
        };
        if topics.is_some_and(|ts| !ts.contains(&topic)) {
            continue;
        }
        let packed = foxglove::unpack_message(&m.data).ok_or_else(|| ReadError::Decode {
            path: path.to_path_buf(),
            detail: format!(
                "a message on {} is not a kino.PackedMessage",
                m.channel.topic
            ),
        })?;
        let sample = crate::sink::from_packed(topic, packed).map_err(|e| ReadError::Decode {
            path: path.to_path_buf(),
            detail: format!(
                "{} (was the file written with another schema version?): {e}",
                m.channel.topic
            ),
        })?;
        out.push(Recorded {
            log_time: m.log_time,
            sample,
        });
    }
    out.sort_by_key(|r| r.log_time);
    Ok(out)
}

/// A camera image of a recording (RGB8).
#[derive(Debug, Clone)]
pub struct Image {
    pub log_time: u64,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// The images of an image channel (`/camera/head/image`, `/camera/image`) in time order.
pub fn images(path: &Path, topic: &str) -> Result<Vec<Image>, ReadError> {
    use kino_viz::foxglove::Decode;
    let buf = read_file(path)?;
    check_magic(path, &buf)?;
    let (msgs, _) = messages(&buf);
    let mut out = Vec::new();
    let mut seen = false;
    for m in msgs {
        if m.channel.topic != topic {
            continue;
        }
        seen = true;
        let img = kino_viz::foxglove::messages::RawImage::decode(&m.data[..]).map_err(|e| {
            ReadError::Decode {
                path: path.to_path_buf(),
                detail: format!("a message on {topic} is not a foxglove.RawImage: {e}"),
            }
        })?;
        let (w, h) = (img.width as usize, img.height as usize);
        if img.encoding != "rgb8" || img.step as usize != 3 * w || img.data.len() != 3 * w * h {
            return Err(ReadError::Decode {
                path: path.to_path_buf(),
                detail: format!(
                    "{topic}: a {w}x{h} image with encoding {:?}, step {}, {} bytes (rgb8, 3·width, 3·width·height \
                     expected)",
                    img.encoding,
                    img.step,
                    img.data.len()
                ),
            });
        }
        out.push(Image {
            log_time: m.log_time,
            width: w,
            height: h,
            rgb: img.data.to_vec(),
        });
    }
    if !seen {
        return Err(ReadError::NoTopic {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            available: "see kino inspect".into(),
        });
    }
    out.sort_by_key(|i| i.log_time);
    Ok(out)
}

/// One step of a field path: an object key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Step {
    Key(String),
    Index(usize),
}

/// Parses `a.b[3].c` (also `q[3]`, `header.seq`).
fn parse_path(field: &str) -> Option<Vec<Step>> {
    let mut steps = Vec::new();
    for part in field.split('.') {
        let mut rest = part;
        let key_end = rest.find('[').unwrap_or(rest.len());
        if rest[..key_end].contains(']') {
            return None;
        }
        if key_end > 0 {
            steps.push(Step::Key(rest[..key_end].to_string()));
        }
        rest = &rest[key_end..];
        while let Some(r) = rest.strip_prefix('[') {
            let close = r.find(']')?;
            steps.push(Step::Index(r[..close].trim().parse().ok()?));
            rest = &r[close + 1..];
        }
        if !rest.is_empty() {
            return None;
        }
    }
    (!steps.is_empty()).then_some(steps)
}

fn lookup<'a>(v: &'a serde_json::Value, steps: &[Step]) -> Option<&'a serde_json::Value> {
    steps.iter().try_fold(v, |v, s| match s {
        Step::Key(k) => v.get(k),
        Step::Index(i) => v.get(*i),
    })
}

/// A numeric series: (seconds since the recording's first message, value).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Series {
    pub topic: String,
    pub field: String,
    pub points: Vec<(f64, f64)>,
    /// Messages without a numeric value at the path.
    pub skipped: u64,
}

/// JSON channels, and the protobuf channels of the Foxglove schemas `kino_viz` decodes.
fn plottable(c: &mcap::Channel) -> bool {
    c.message_encoding == "json"
        || (c.message_encoding == "protobuf"
            && c.schema
                .as_ref()
                .is_some_and(|s| s.name.starts_with("foxglove.")))
}

/// The values of `field` (a JSON path such as `q[3]` or `header.seq`) on the channel `topic` (`/goal` or `goal`;
/// a JSON channel, or a Foxglove one such as `/tf` read by its schema's field names).
pub fn series(path: &Path, topic: &str, field: &str) -> Result<Series, ReadError> {
    let steps = parse_path(field).ok_or_else(|| ReadError::Decode {
        path: path.to_path_buf(),
        detail: format!("cannot parse field path {field:?} (write it like q[3] or header.seq)"),
    })?;
    let buf = read_file(path)?;
    check_magic(path, &buf)?;
    let (msgs, _) = messages(&buf);
    let want = if topic.starts_with('/') {
        topic.to_string()
    } else {
        format!("/{topic}")
    };
    let start = msgs.iter().map(|m| m.log_time).min().unwrap_or(0);
    let mut points = Vec::new();
    let mut skipped = 0;
    let mut found = false;
    for m in &msgs {
        if m.channel.topic != want || !plottable(&m.channel) {
            continue;
        }
        found = true;
        let value = match m.channel.message_encoding.as_str() {
            "json" => serde_json::from_slice::<serde_json::Value>(&m.data).ok(),
            // The Foxglove channels (SDK types, protobuf): decoded and read by the schema's field names.
            _ => m
                .channel
                .schema
                .as_ref()
                .and_then(|s| kino_viz::json_of(&s.name, &m.data)),
        };
        match value
            .as_ref()
            .and_then(|v| lookup(v, &steps))
            .and_then(|v| v.as_f64())
        {
            Some(y) => points.push(((m.log_time - start) as f64 / 1e9, y)),
            None => skipped += 1,
        }
    }
    if !found {
        let mut available: Vec<String> = msgs
            .iter()
            .filter(|m| plottable(&m.channel))
            .map(|m| m.channel.topic.clone())
            .collect();
        available.sort();
        available.dedup();
        return Err(ReadError::NoTopic {
            path: path.to_path_buf(),
            topic: want,
            available: available.join(", "),
        });
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Series {
        topic: want,
        field: field.to_string(),
        points,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_paths_parse_keys_and_indices() {
        assert_eq!(
            parse_path("header.seq").unwrap(),
            vec![Step::Key("header".into()), Step::Key("seq".into())]
        );
        assert_eq!(
            parse_path("q[3]").unwrap(),
            vec![Step::Key("q".into()), Step::Index(3)]
        );
        assert_eq!(
            parse_path("goals[2][1]").unwrap(),
            vec![Step::Key("goals".into()), Step::Index(2), Step::Index(1)]
        );
        assert!(parse_path("q[x]").is_none());
        assert!(parse_path("q]").is_none());
        assert!(parse_path("").is_none());
    }

    #[test]
    fn a_file_that_is_not_mcap_is_refused_with_its_name() {
        let dir = std::env::temp_dir().join(format!("rec-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("not.mcap");
        std::fs::write(&p, b"hello world, not an mcap").unwrap();
        let e = inspect(&p).unwrap_err();
        assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
        assert!(e.to_string().contains("not.mcap"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
