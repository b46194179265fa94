//! Round trip, crash safety, failure reporting, inspection, plots and replay of recordings.

mod common;

use common::*;
use ipc_schemas::Topic;
use kino_recorder::read::{self, Recorded};
use kino_recorder::recorder::{spawn, spawn_with, RecorderConfig, RecorderError};
use kino_recorder::replay::{self, ReplayConfig, StampMode};
use kino_recorder::sink::{self, Sample};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

fn test_config(root: &str, dir: &Path) -> RecorderConfig {
    let mut cfg = RecorderConfig::new(root, dir);
    // Tests share two cores with builds: the recorder under test keeps a normal priority.
    cfg.nice = 0;
    cfg
}

fn by_topic(msgs: &[Recorded]) -> BTreeMap<&'static str, Vec<Vec<u8>>> {
    let mut m: BTreeMap<&'static str, Vec<Vec<u8>>> = BTreeMap::new();
    for r in msgs {
        m.entry(sink::topic(&r.sample).name())
            .or_default()
            .push(sink::packed(&r.sample).unwrap());
    }
    m
}

fn packed_of(p: &Published) -> BTreeMap<&'static str, Vec<Vec<u8>>> {
    use kino_recorder::codec::encode;
    let mut m: BTreeMap<&'static str, Vec<Vec<u8>>> = BTreeMap::new();
    m.insert("robot_state", p.states.iter().map(encode).collect());
    m.insert("joint_command", p.commands.iter().map(encode).collect());
    m.insert("goal", p.goals.iter().map(encode).collect());
    m.insert("object_state", p.objects.iter().map(encode).collect());
    m.insert("control_status", p.statuses.iter().map(encode).collect());
    m.insert("planner_log", p.logs.iter().map(encode).collect());
    m.insert("vlm_request", p.vlm_requests.iter().map(encode).collect());
    m.insert("vlm_reply", p.vlm_replies.iter().map(encode).collect());
    m.insert("safety_override", p.overrides.iter().map(encode).collect());
    m
}

fn seq_of(bytes: &[u8]) -> u64 {
    u64::from_le_bytes(bytes[..8].try_into().unwrap())
}

/// Every recorded message equals the published message with its sequence number, in published order; returns
/// how many of each topic were recorded.
fn assert_recorded_subset(
    recorded: &BTreeMap<&'static str, Vec<Vec<u8>>>,
    published: &BTreeMap<&'static str, Vec<Vec<u8>>>,
) {
    for (topic, rec) in recorded {
        let pubd = &published[topic];
        let mut last = 0;
        for r in rec {
            let seq = seq_of(r);
            assert!(
                seq > last,
                "{topic}: sequence {seq} after {last}: out of order"
            );
            last = seq;
            let p = pubd
                .iter()
                .find(|p| seq_of(p) == seq)
                .unwrap_or_else(|| panic!("{topic}: seq {seq} never published"));
            assert_eq!(
                r, p,
                "{topic} seq {seq}: recorded bytes differ from the published message"
            );
        }
    }
}

#[test]
fn a_recorded_run_reads_back_identically_with_the_project_reader_and_the_independent_python_reader()
{
    let root = root("rt");
    let dir = dir("rt");
    let rec = spawn(test_config(&root, &dir)).unwrap();
    let published = publish_run(&root, 200.0, Duration::from_secs(2), None);
    let summary = rec.stop().unwrap();
    assert!(summary.stats.failure.is_none());

    // Project reader: every sample the recorder saw is in the file, byte-identical, in order; the samples it
    // did not see are exactly the sequence gaps it counted.
    let msgs = read::bus_messages(&summary.path, None).unwrap();
    let recorded = by_topic(&msgs);
    let pubd = packed_of(&published);
    assert_recorded_subset(&recorded, &pubd);
    for (topic, n) in published.counts() {
        let c = summary.stats.topics[topic];
        let in_file = recorded.get(topic).map(|v| v.len() as u64).unwrap_or(0);
        assert_eq!(c.queue_drops, 0, "{topic}");
        assert_eq!(
            in_file, c.received,
            "{topic}: file holds {in_file}, recorder received {}",
            c.received
        );
        // Sequence gaps account for every publication the recorder did not see (the first one only if the
        // publisher was faster than the recorder's first poll).
        assert!(
            c.received + c.missed == n || c.received + c.missed + 1 == n,
            "{topic}: received {} + missed {} != published {n}",
            c.received,
            c.missed
        );
    }
    // Event streams (16 deep) lose nothing.
    for t in ["planner_log", "vlm_request", "vlm_reply", "safety_override"] {
        assert_eq!(recorded[t].len() as u64, published.counts()[t], "{t}");
    }
    // The derived channels a person looks at are there.
    let report = read::inspect(&summary.path).unwrap();
    assert!(report.has_summary && report.error.is_none());
    let topic = |name: &str| {
        report
            .topics
            .iter()
            .find(|t| t.topic == name)
            .unwrap_or_else(|| panic!("no {name}"))
    };
    assert_eq!(topic("/tf").schema, "foxglove.FrameTransforms");
    assert!(
        topic("/tf").count >= 50,
        "FK transforms at 50 Hz over 2 s: {}",
        topic("/tf").count
    );
    assert_eq!(topic("/markers").schema, "foxglove.SceneUpdate");
    assert_eq!(topic("/vlm/image").schema, "foxglove.RawImage");
    assert_eq!(topic("/vlm/image").count, 1);
    assert_eq!(topic("/camera/image").count, 1);
    assert_eq!(
        topic("/camera/head/image").count,
        1,
        "the head camera's frame on its own channel"
    );
    assert_eq!(topic("/vlm/latency").count, 1);
    assert_eq!(topic("/robot_state").encoding, "json");
    assert_eq!(topic("/raw/robot_state").schema, "kino.PackedMessage");

    // The world → pelvis transform carries the state's root position.
    let last_state = msgs.iter().rev().find_map(|m| match &m.sample {
        Sample::RobotState(s) => Some(*s),
        _ => None,
    });
    let tf = read::series(&summary.path, "/tf", "transforms[0].translation.z").unwrap();
    assert!((tf.points.last().unwrap().1 - last_state.unwrap().root_pos[2] as f64).abs() < 1e-6);

    // Independent reader: the PyPI mcap package decodes every message; counts and values match.
    let py = python_check(&summary.path);
    assert_eq!(py["error_count"], 0, "{py}");
    assert_eq!(py["has_summary"], true);
    for (t, v) in &recorded {
        assert_eq!(
            py["counts"][format!("/raw/{t}")].as_u64().unwrap(),
            v.len() as u64,
            "{t}"
        );
        assert_eq!(
            py["counts"][format!("/{t}")].as_u64().unwrap(),
            v.len() as u64,
            "{t}"
        );
    }
    for (name, n) in py["counts"].as_object().unwrap() {
        assert_eq!(py["summary_counts"][name], *n, "summary count of {name}");
    }
    let q_sum: f64 = msgs
        .iter()
        .filter_map(|m| match &m.sample {
            Sample::RobotState(s) => Some(s.q.iter().map(|v| *v as f64).sum::<f64>()),
            _ => None,
        })
        .sum();
    assert!(
        (py["q_sum"].as_f64().unwrap() - q_sum).abs() < 1e-6 * q_sum.abs().max(1.0),
        "{py}"
    );
    assert_eq!(py["packed_checked"].as_u64().unwrap(), msgs.len() as u64);
    // The Foxglove channels (the SDK's types and schemas) decode in the independent reader too, every message,
    // and the last world → pelvis transform carries the last state's root height.
    for t in [
        "/tf",
        "/markers",
        "/camera/image",
        "/camera/head/image",
        "/vlm/image",
    ] {
        assert_eq!(
            py["foxglove_decoded"][t].as_u64(),
            Some(topic(t).count),
            "{t}: {py}"
        );
    }
    let tf = &py["tf_last"];
    assert_eq!(
        (tf["parent"].as_str(), tf["child"].as_str()),
        (Some("world"), Some("pelvis"))
    );
    assert!((tf["z"].as_f64().unwrap() - last_state.unwrap().root_pos[2] as f64).abs() < 1e-6);
    assert_eq!(tf["stamp_ns"], tf["log_time"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_output_directory_is_a_clear_error_at_start_up() {
    let dir = dir("unwritable");
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, b"x").unwrap();
    let e = spawn(test_config(&root("unwr"), &blocker.join("run")))
        .err()
        .expect("must refuse");
    assert!(matches!(e, RecorderError::OutputDir { .. }), "{e}");
    assert!(e.to_string().contains("a-file/run"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_at_start_up_is_a_clear_error() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let e = spawn_with(
        test_config(&root("full"), Path::new("/dev")),
        "/dev/full".into(),
        full,
    )
    .err()
    .expect("must refuse");
    assert!(matches!(e, RecorderError::Write { .. }), "{e}");
    assert!(
        e.to_string().contains("/dev/full") && e.to_string().to_lowercase().contains("space"),
        "{e}"
    );
}

/// A file that accepts `room` bytes, then fails like a full disk.
struct FillingDisk {
    buf: std::io::Cursor<Vec<u8>>,
    room: usize,
}

impl Write for FillingDisk {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if self.buf.position() as usize + b.len() > self.room {
            return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
        }
        self.buf.write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FillingDisk {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.buf.seek(p)
    }
}

#[test]
fn a_disk_that_fills_up_mid_run_stops_the_recording_with_a_report_and_never_blocks_the_publishers()
{
    let root = root("fill");
    let mut cfg = test_config(&root, Path::new("/tmp"));
    cfg.flush_period = Duration::from_millis(100);
    let sink = FillingDisk {
        buf: std::io::Cursor::new(Vec::new()),
        room: 150_000,
    };
    let rec = spawn_with(cfg, "/virtual/full.mcap".into(), sink).unwrap();
    let bus = kino_bus::Bus::new(&root, "fill-pub", ipc_schemas::source::TEST).unwrap();
    let mut state = bus.publisher::<ipc_schemas::RobotState>().unwrap();
    let start = Instant::now();
    let mut slowest = Duration::ZERO;
    let mut sent = 0;
    while start.elapsed() < Duration::from_secs(6) && !(rec.has_failed() && sent > 2000) {
        let t = Instant::now();
        state.publish(&ipc_schemas::RobotState::default()).unwrap();
        slowest = slowest.max(t.elapsed());
        sent += 1;
        std::thread::sleep(Duration::from_micros(500));
    }
    assert!(
        rec.has_failed(),
        "150 kB of room must run out within 6 s at 2 kHz"
    );
    // Publishing went on after the failure without blocking (the bus overwrites; nobody waits for the recorder).
    assert!(sent > 2000, "only {sent} publications");
    assert!(
        slowest < Duration::from_millis(200),
        "a publish took {slowest:?}"
    );
    let failure = rec.stats().failure.expect("reported");
    assert!(failure.contains("/virtual/full.mcap"), "{failure}");
    let e = rec.stop().unwrap_err();
    assert!(matches!(e, RecorderError::Write { .. }), "{e}");
}

fn recorder_bin(root: &str, dir: &Path) -> (std::process::Child, std::path::PathBuf) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_recorder"))
        .args(["--root", root, "--out"])
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The first line is the file's path.
    let mut stdout = child.stdout.take().unwrap();
    let mut line = Vec::new();
    let mut b = [0u8; 1];
    while stdout.read(&mut b).unwrap() == 1 && b[0] != b'\n' {
        line.push(b[0]);
    }
    let line = String::from_utf8(line).unwrap();
    let path = line
        .strip_prefix("recording ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    (child, path.into())
}

#[test]
fn the_recorder_process_prints_its_file_and_finishes_it_cleanly_on_sigterm() {
    let root = root("term");
    let dir = dir("term");
    let (mut child, path) = recorder_bin(&root, &dir);
    assert!(path.starts_with(&dir));
    let published = publish_run(&root, 100.0, Duration::from_millis(800), None);
    // SAFETY: kill on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let report = read::inspect(&path).unwrap();
    assert!(report.has_summary && report.error.is_none(), "{report:?}");
    let logs = report
        .topics
        .iter()
        .find(|t| t.topic == "/raw/planner_log")
        .unwrap();
    assert_eq!(logs.count, published.logs.len() as u64);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recorder_killed_with_sigkill_leaves_a_file_readable_to_its_last_chunk_and_recovery_makes_it_whole(
) {
    let root = root("kill");
    let dir = dir("kill");
    let (mut child, path) = recorder_bin(&root, &dir);
    // A "random" moment between 1.2 and 2.0 s (pid-derived: reproducible per run, different across runs).
    let kill_after = Duration::from_millis(1200 + (std::process::id() as u64 * 7919) % 800);
    let publisher = {
        let root = root.clone();
        std::thread::spawn(move || publish_run(&root, 200.0, Duration::from_millis(2500), None))
    };
    std::thread::sleep(kill_after);
    child.kill().unwrap(); // SIGKILL
    let _ = child.wait();
    let published = publisher.join().unwrap();

    // The mcap crate's reader reads the damaged file up to its last complete chunk, then reports the damage.
    let buf = std::fs::read(&path).unwrap();
    assert!(
        mcap::Summary::read(&buf)
            .map(|s| s.is_none())
            .unwrap_or(true),
        "a killed recorder wrote no summary"
    );
    let mut readable = Vec::new();
    let mut error = None;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        match m {
            Ok(m) => readable.push(m),
            Err(e) => {
                error = Some(e);
                break;
            }
        }
    }
    assert!(
        error.is_some(),
        "a file cut by kill -9 ends in a damaged record"
    );
    let before = read::bus_messages(&path, None).unwrap();
    assert!(
        before.len() > 100,
        "flushed every 0.5 s: at least the first chunk is on disk ({} messages)",
        before.len()
    );
    assert_recorded_subset(&by_topic(&before), &packed_of(&published));

    // Recovery: a valid file with a summary holding every message of every complete chunk.
    let out = dir.join("recovered.mcap");
    let r = read::recover(&path, &out).unwrap();
    assert_eq!(r.messages, readable.len() as u64);
    assert!(r.input_error.is_some());
    let rbuf = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&rbuf)
        .unwrap()
        .expect("recovered file has a summary");
    assert_eq!(
        summary.stats.as_ref().unwrap().message_count,
        readable.len() as u64
    );
    let recovered: Vec<_> = mcap::MessageStream::new(&rbuf)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(recovered.len(), readable.len());
    for (a, b) in readable.iter().zip(&recovered) {
        assert_eq!(
            (a.channel.topic.as_str(), a.log_time, a.sequence, &a.data),
            (b.channel.topic.as_str(), b.log_time, b.sequence, &b.data)
        );
        assert_eq!(a.channel.metadata, b.channel.metadata);
    }
    let report = read::inspect(&out).unwrap();
    assert!(report.has_summary && report.error.is_none());
    let py = python_check(&out);
    assert_eq!(py["error_count"], 0, "{py}");
    assert_eq!(py["has_summary"], true);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn inspect_reports_topics_counts_rates_time_range_and_a_gap() {
    let root = root("insp");
    let dir = dir("insp");
    let rec = spawn(test_config(&root, &dir)).unwrap();
    let published = publish_run(
        &root,
        100.0,
        Duration::from_millis(1500),
        Some(Duration::from_millis(400)),
    );
    let summary = rec.stop().unwrap();
    let report = read::inspect(&summary.path).unwrap();
    let state = report
        .topics
        .iter()
        .find(|t| t.topic == "/raw/robot_state")
        .unwrap();
    let received = summary.stats.topics["robot_state"].received;
    assert_eq!(state.count, received);
    let missed = summary.stats.topics["robot_state"].missed;
    assert!(published.states.len() as u64 - (received + missed) <= 1);
    let expected_rate = (received - 1) as f64 / (state.last_s - state.first_s);
    assert!(
        (state.rate_hz - expected_rate).abs() < 1e-6 && state.rate_hz > 10.0,
        "rate {}",
        state.rate_hz
    );
    assert!(state.gaps >= 1 && state.max_interval_s > 0.35, "{state:?}");
    assert_eq!(
        state.seq_missing,
        summary.stats.topics["robot_state"].missed
    );
    let first = published.states[0].header.stamp_ns as f64 / 1e9;
    assert!(
        report.start_s <= first + 0.05 && report.end_s >= report.start_s + 1.8,
        "{} .. {}",
        report.start_s,
        report.end_s
    );
    let j = serde_json::to_value(&report).unwrap();
    assert!(j["topics"][0]["topic"].is_string() && j["topics"][0]["rate_hz"].is_number());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plot_draws_a_png_of_a_numeric_field_and_names_the_topics_when_one_is_unknown() {
    let root = root("plot");
    let dir = dir("plot");
    let rec = spawn(test_config(&root, &dir)).unwrap();
    publish_run(&root, 100.0, Duration::from_millis(600), None);
    let summary = rec.stop().unwrap();
    let s = read::series(&summary.path, "robot_state", "q[3]").unwrap();
    assert!(s.points.len() > 30 && s.skipped == 0);
    let out = dir.join("q3.png");
    kino_recorder::plot::plot_series(&s, &out, 640, 360).unwrap();
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let e = read::series(&summary.path, "nope", "x")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/robot_state") && e.contains("/nope"), "{e}");
    let missing = read::series(&summary.path, "robot_state", "no_such_field").unwrap();
    assert!(missing.points.is_empty() && missing.skipped > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replay_reproduces_the_recorded_sequence_on_the_bus_in_order_and_byte_for_byte() {
    let (root_a, root_b) = (root("repa"), root("repb"));
    let dir = dir("rep");
    let rec_a = spawn(test_config(&root_a, &dir)).unwrap();
    publish_run(&root_a, 50.0, Duration::from_millis(1600), None);
    let a = rec_a.stop().unwrap();
    let recorded_a = read::bus_messages(&a.path, None).unwrap();

    let rec_b = spawn(test_config(&root_b, &dir)).unwrap();
    let mut cfg = ReplayConfig::new(&root_b);
    cfg.stamps = StampMode::Original;
    cfg.speed = Some(0.5);
    cfg.wait_for_subscribers = Duration::from_secs(2);
    let report = replay::replay(&a.path, &cfg, &AtomicBool::new(false)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let b = rec_b.stop().unwrap();
    assert!(
        report.duration_s >= report.recorded_s * 2.0 - 0.05,
        "recorded timing at half speed: {report:?}"
    );
    assert_eq!(
        report.published.values().sum::<u64>(),
        recorded_a.len() as u64
    );
    let recorded_b = read::bus_messages(&b.path, None).unwrap();
    // The second recording is the first one, in order and byte for byte, except for samples a latest-value
    // topic overwrote before the second recorder polled (a loaded machine): those are exactly its sequence gaps.
    let seq = |v: &[Recorded]| {
        v.iter()
            .map(|r| (sink::topic(&r.sample), sink::packed(&r.sample).unwrap()))
            .collect::<Vec<_>>()
    };
    let (sa, sb) = (seq(&recorded_a), seq(&recorded_b));
    let mut it = sa.iter();
    for (i, y) in sb.iter().enumerate() {
        assert!(
            it.any(|x| x == y),
            "replayed message {i} ({:?}) is not next in the original sequence",
            y.0
        );
    }
    for (topic, c) in &b.stats.topics {
        let n = sa.iter().filter(|x| x.0.name() == topic).count() as u64;
        // Gaps already in the first recording reappear as gaps in the second.
        let gaps_in_a = a.stats.topics[topic].missed;
        assert_eq!(
            c.received + c.missed,
            n + gaps_in_a,
            "{topic}: {c:?} of {n} (+{gaps_in_a} gaps in the original)"
        );
        let queue = !kino_bus::is_latest_value(Topic::from_name(topic).unwrap());
        if queue {
            assert_eq!(c.received, n, "{topic}: event streams lose nothing");
        }
    }

    // Shifted stamps (the default) change only the time stamps, keeping the spacing.
    let root_c = root("repc");
    let rec_c = spawn(test_config(&root_c, &dir)).unwrap();
    let mut cfg = ReplayConfig::new(&root_c);
    cfg.speed = Some(4.0);
    cfg.topics = Some(vec![Topic::Goal, Topic::PlannerLog]);
    cfg.wait_for_subscribers = Duration::from_secs(2);
    replay::replay(&a.path, &cfg, &AtomicBool::new(false)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let c = rec_c.stop().unwrap();
    let recorded_c = read::bus_messages(&c.path, None).unwrap();
    let only = |v: &[Recorded], t: Topic| {
        v.iter()
            .filter(|r| sink::topic(&r.sample) == t)
            .map(|r| r.sample.clone())
            .collect::<Vec<_>>()
    };
    assert!(only(&recorded_c, Topic::RobotState).is_empty());
    let (ga, gc) = (
        only(&recorded_a, Topic::Goal),
        only(&recorded_c, Topic::Goal),
    );
    assert_eq!(
        gc.len() as u64 + c.stats.topics["goal"].missed,
        ga.len() as u64
    );
    assert_eq!(
        only(&recorded_c, Topic::PlannerLog).len(),
        only(&recorded_a, Topic::PlannerLog).len()
    );
    let shift = gc[0].header().stamp_ns as i128
        - ga.iter()
            .find(|x| x.header().seq == gc[0].header().seq)
            .unwrap()
            .header()
            .stamp_ns as i128;
    assert!(shift > 0);
    for y in &gc {
        let x = ga
            .iter()
            .find(|x| x.header().seq == y.header().seq)
            .expect("replayed goal was recorded");
        let (Sample::Goal(x), Sample::Goal(y)) = (x, y) else {
            unreachable!()
        };
        assert_eq!(y.header.stamp_ns as i128 - x.header.stamp_ns as i128, shift);
        let mut y2 = *y;
        y2.header.stamp_ns = x.header.stamp_ns;
        assert_eq!(&y2, x);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
