//! The recorder process: a **poller** thread that drains every subscription into a bounded queue (never
//! blocking: when the queue is full a sample is dropped and counted; the last quarter of the queue is kept for the
//! event topics — goals, planner log, safety overrides, VLM traffic — so a writer falling behind the 500 Hz streams
//! thins those streams and keeps every event) and a **writer** thread that turns samples
//! into MCAP records, compresses chunks in-thread and closes a chunk at least every `flush_period` so a `kill -9`
//! loses at most that much. Both threads run at nice 19, optionally pinned to the non-real-time cores.
//!
//! Why two threads: compressing a 1 MiB chunk takes milliseconds; the bus's state and command channels hold only
//! the latest sample, so a single thread would miss every sample published while it compresses.

use crate::sink::{DerivedRates, FileOptions, Sample, Sink, TopicCounts, RECORDED};
use kino_bus::tap::Tap;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Errors of the recorder; start-up errors name the path or service.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error("cannot create the output directory {path}: {source}")]
    OutputDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot create the recording {path}: {source}")]
    CreateFile {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write the recording {path}: {detail}")]
    Write { path: PathBuf, detail: String },
    #[error("bus: {0}")]
    Bus(#[from] kino_bus::BusError),
    #[error("recorder thread failed: {0}")]
    Thread(String),
}

/// An error with its chain of causes ("I/O error: No space left on device").
pub(crate) fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// Configuration of one recording.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// Bus root to record.
    pub root: String,
    /// Directory of the run; the file is `<out_dir>/<file_name>`.
    pub out_dir: PathBuf,
    /// File name; default `kino-<root>-<unix seconds>-<pid>.mcap`.
    pub file_name: Option<String>,
    /// Sleep between polls of the subscriptions. The latest-value channels must be polled at least twice per
    /// publication period to see every sample.
    pub poll_period: Duration,
    /// A chunk is closed and flushed at least this often.
    pub flush_period: Duration,
    pub file: FileOptions,
    pub rates: DerivedRates,
    /// Samples the queue between poller and writer holds.
    pub queue_capacity: usize,
    /// CPUs the recorder's threads may use (the non-real-time cores); `None` = leave the affinity alone.
    pub cpus: Option<Vec<usize>>,
    /// Nice value of both threads (19 = lowest priority).
    pub nice: i32,
    /// iceoryx2 node name.
    pub node_name: String,
}

impl RecorderConfig {
    pub fn new(root: &str, out_dir: impl Into<PathBuf>) -> Self {
        Self {
            root: root.to_string(),
            out_dir: out_dir.into(),
            file_name: None,
            poll_period: Duration::from_micros(50),
            flush_period: Duration::from_millis(500),
            file: FileOptions::default(),
            rates: DerivedRates::default(),
            queue_capacity: 16_384,
            cpus: None,
            nice: 19,
            node_name: format!("recorder-{}", std::process::id()),
        }
    }

    /// The recording's path.
    pub fn path(&self) -> PathBuf {
        let name = self.file_name.clone().unwrap_or_else(|| {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            format!("kino-{}-{secs}-{}.mcap", self.root, std::process::id())
        });
        self.out_dir.join(name)
    }
}

/// Live counters shared by the recorder's threads.
#[derive(Debug, Default)]
struct Shared {
    received: [AtomicU64; RECORDED.len()],
    missed: [AtomicU64; RECORDED.len()],
    queue_drops: [AtomicU64; RECORDED.len()],
    queue_len: AtomicUsize,
    messages: AtomicU64,
    payload_bytes: AtomicU64,
    file_bytes: AtomicU64,
    poller_cpu_ns: AtomicU64,
    writer_cpu_ns: AtomicU64,
    /// Longest time between two poll rounds, and rounds that started more than 2 ms after the previous one (the
    /// poller was not running: every latest-value sample published meanwhile but the last is lost).
    max_round_gap_ns: AtomicU64,
    long_round_gaps: AtomicU64,
    failed: AtomicBool,
    failure: Mutex<Option<String>>,
}

impl Shared {
    fn counts(&self) -> [TopicCounts; RECORDED.len()] {
        std::array::from_fn(|i| TopicCounts {
            received: self.received[i].load(Ordering::Relaxed),
            missed: self.missed[i].load(Ordering::Relaxed),
            queue_drops: self.queue_drops[i].load(Ordering::Relaxed),
        })
    }

    fn fail(&self, msg: String) {
        let mut f = self.failure.lock().unwrap_or_else(|e| e.into_inner());
        if f.is_none() {
            *f = Some(msg);
        }
        self.failed.store(true, Ordering::SeqCst);
    }
}

/// A snapshot of the recorder's counters.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RecorderStats {
    pub topics: BTreeMap<String, TopicCounts>,
    pub queue_len: usize,
    /// MCAP messages written (bus samples plus derived channels).
    pub messages: u64,
    /// Uncompressed bytes of those messages.
    pub payload_bytes: u64,
    /// Bytes in the file so far (as of the last flush).
    pub file_bytes: u64,
    /// CPU time of the poller and writer threads, ns.
    pub poller_cpu_ns: u64,
    pub writer_cpu_ns: u64,
    /// Longest gap between two poll rounds, ns, and the rounds that came more than 2 ms late.
    pub max_round_gap_ns: u64,
    pub long_round_gaps: u64,
    /// Why the recording stopped early, if it did.
    pub failure: Option<String>,
}

/// What a finished recording holds.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RecordingSummary {
    pub path: PathBuf,
    pub stats: RecorderStats,
    pub duration_s: f64,
}

/// A running recorder.
pub struct RecorderHandle {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    poller: Option<JoinHandle<()>>,
    writer: Option<JoinHandle<Result<(), RecorderError>>>,
    started: Instant,
}

impl RecorderHandle {
    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn stats(&self) -> RecorderStats {
        let s = &self.shared;
        RecorderStats {
            topics: RECORDED
                .iter()
                .zip(s.counts())
                .map(|(t, c)| (t.name().to_string(), c))
                .collect(),
            queue_len: s.queue_len.load(Ordering::Relaxed),
            messages: s.messages.load(Ordering::Relaxed),
            payload_bytes: s.payload_bytes.load(Ordering::Relaxed),
            file_bytes: s.file_bytes.load(Ordering::Relaxed),
            poller_cpu_ns: s.poller_cpu_ns.load(Ordering::Relaxed),
            writer_cpu_ns: s.writer_cpu_ns.load(Ordering::Relaxed),
            max_round_gap_ns: s.max_round_gap_ns.load(Ordering::Relaxed),
            long_round_gaps: s.long_round_gaps.load(Ordering::Relaxed),
            failure: s.failure.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        }
    }

    /// True once the recording stopped on its own (a write failed).
    pub fn has_failed(&self) -> bool {
        self.shared.failed.load(Ordering::SeqCst)
    }

    /// Stops polling, writes what is queued, the summary section, and closes the file.
    pub fn stop(mut self) -> Result<RecordingSummary, RecorderError> {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(p) = self.poller.take() {
            p.join()
                .map_err(|_| RecorderError::Thread("poller panicked".into()))?;
        }
        let result = match self.writer.take() {
            Some(w) => w
                .join()
                .map_err(|_| RecorderError::Thread("writer panicked".into()))?,
            None => Ok(()),
        };
        result?;
        Ok(RecordingSummary {
            path: self.path.clone(),
            stats: self.stats(),
            duration_s: self.started.elapsed().as_secs_f64(),
        })
    }
}

impl Drop for RecorderHandle {
    fn drop(&mut self) {
        // A dropped handle still finishes the file cleanly.
        self.stop.store(true, Ordering::SeqCst);
        if let Some(p) = self.poller.take() {
            let _ = p.join();
        }
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

/// A `Write + Seek` that counts bytes written (the file size without a stat call).
struct Counting<W> {
    inner: W,
    shared: Arc<Shared>,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.shared
            .file_bytes
            .fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counting<W> {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn lower_priority(cfg: &RecorderConfig) {
    // Best effort: a recorder without these still records; the outcome is not worth failing a run over.
    let _ = kino_rt::set_nice(cfg.nice);
    if let Some(cpus) = &cfg.cpus {
        let _ = kino_rt::set_affinity_set(cpus);
    }
}

fn run_info(cfg: &RecorderConfig) -> BTreeMap<String, String> {
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let mut m = BTreeMap::new();
    m.insert("root".into(), cfg.root.clone());
    m.insert(
        "schema_version".into(),
        ipc_schemas::SCHEMA_VERSION.to_string(),
    );
    m.insert("start_unix_ns".into(), wall.to_string());
    // Log times are CLOCK_MONOTONIC (the bus's clock); this pair maps them to wall-clock time.
    m.insert(
        "start_monotonic_ns".into(),
        ipc_schemas::monotonic_ns().to_string(),
    );
    m.insert("joint_names".into(), kino_robot::joint_names().join(","));
    m.insert("tf_hz".into(), cfg.rates.tf_hz.to_string());
    m
}

/// Starts recording `cfg.root` into a new file. Fails at start-up (and writes nothing to the bus) when the
/// directory or file cannot be created or the first bytes cannot be written.
pub fn spawn(cfg: RecorderConfig) -> Result<RecorderHandle, RecorderError> {
    kino_rt::paths::create_private_dir(&cfg.out_dir).map_err(|source| {
        RecorderError::OutputDir {
            path: cfg.out_dir.clone(),
            source,
        }
    })?;
    // A recorder restarted into the same run directory (after a crash or a kill) never overwrites what its
    // predecessor wrote: it continues in `<name>.1.mcap`, `<name>.2.mcap`, ….
    let first = cfg.path();
    let mut path = first.clone();
    let mut n = 0u32;
    let file = loop {
        match File::options().write(true).create_new(true).open(&path) {
            Ok(f) => break f,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 10_000 => {
                n += 1;
                let stem = first.file_stem().unwrap_or_default().to_string_lossy();
                path = first.with_file_name(format!("{stem}.{n}.mcap"));
            }
            Err(source) => {
                return Err(RecorderError::CreateFile {
                    path: path.clone(),
                    source,
                })
            }
        }
    };
    spawn_with(cfg, path, file)
}

/// Like [`spawn`] on an already opened sink (tests use failing sinks; `path` is only for messages).
pub fn spawn_with<W: Write + Seek + Send + 'static>(
    cfg: RecorderConfig,
    path: PathBuf,
    sink: W,
) -> Result<RecorderHandle, RecorderError> {
    let shared = Arc::new(Shared::default());
    let write_err = |e: mcap::McapError| RecorderError::Write {
        path: path.clone(),
        detail: chain(&e),
    };
    let counting = Counting {
        inner: BufWriter::with_capacity(1 << 20, sink),
        shared: shared.clone(),
    };
    let mut sink = Sink::new(counting, cfg.file, cfg.rates, run_info(&cfg)).map_err(write_err)?;
    // Put the header on disk now: a full disk or a broken file shows up here, not minutes into a run.
    sink.flush().map_err(write_err)?;

    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::sync_channel::<(Sample, u64)>(cfg.queue_capacity);
    let (ready_tx, ready_rx) = mpsc::sync_channel::<Result<(), kino_bus::BusError>>(1);

    let poller = {
        let (cfg, stop, shared) = (cfg.clone(), stop.clone(), shared.clone());
        std::thread::Builder::new()
            .name("rec-poll".into())
            // Camera frames (900 kB) pass through this thread's stack.
            .stack_size(32 << 20)
            .spawn(move || poll_loop(cfg, stop, shared, tx, ready_tx))
            .map_err(|e| RecorderError::Thread(e.to_string()))?
    };
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = poller.join();
            return Err(e.into());
        }
        Err(_) => {
            let _ = poller.join();
            return Err(RecorderError::Thread("poller ended during start-up".into()));
        }
    }

    let writer = {
        let (cfg, shared, path) = (cfg.clone(), shared.clone(), path.clone());
        std::thread::Builder::new()
            .name("rec-write".into())
            .spawn(move || {
                let r = write_loop(&cfg, sink, rx, &shared, &path);
                if let Err(e) = &r {
                    shared.fail(e.to_string());
                }
                r
            })
            .map_err(|e| RecorderError::Thread(e.to_string()))?
    };
    Ok(RecorderHandle {
        path,
        stop,
        shared,
        poller: Some(poller),
        writer: Some(writer),
        started: Instant::now(),
    })
}

/// Records until `stop` is set or the recording fails; `on_start` receives the file path first.
pub fn run(
    cfg: RecorderConfig,
    stop: &AtomicBool,
    on_start: impl FnOnce(&Path),
) -> Result<RecordingSummary, RecorderError> {
    let handle = spawn(cfg)?;
    on_start(handle.path());
    while !stop.load(Ordering::SeqCst) && !handle.has_failed() {
        std::thread::sleep(Duration::from_millis(20));
    }
    handle.stop()
}

/// Per-topic sequence tracking: gaps in `header.seq` are samples the bus overwrote before we polled.
#[derive(Default, Clone, Copy)]
struct SeqTrack {
    last: u64,
}

impl SeqTrack {
    fn missed(&mut self, seq: u64) -> u64 {
        let gap = if self.last != 0 && seq > self.last + 1 {
            seq - self.last - 1
        } else {
            0
        };
        // A smaller sequence is a restarted publisher: start counting again from it.
        self.last = seq;
        gap
    }
}

struct Poller {
    tx: mpsc::SyncSender<(Sample, u64)>,
    /// Queue length from which stream samples are dropped (see [`stream_limit`]).
    stream_limit: usize,
    shared: Arc<Shared>,
    seq: [SeqTrack; RECORDED.len()],
    disconnected: bool,
}

impl Poller {
    fn offer(&mut self, s: Sample) {
        let i = crate::sink::topic_index(crate::sink::topic(&s)).expect("recorded topic");
        self.shared.received[i].fetch_add(1, Ordering::Relaxed);
        let missed = self.seq[i].missed(s.header().seq);
        if missed > 0 {
            self.shared.missed[i].fetch_add(missed, Ordering::Relaxed);
        }
        if crate::sink::is_stream(crate::sink::topic(&s))
            && self.shared.queue_len.load(Ordering::Relaxed) >= self.stream_limit
        {
            self.shared.queue_drops[i].fetch_add(1, Ordering::Relaxed);
            return;
        }
        match self.tx.try_send((s, ipc_schemas::monotonic_ns())) {
            Ok(()) => {
                self.shared.queue_len.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) => {
                self.shared.queue_drops[i].fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => {
                self.shared.queue_drops[i].fetch_add(1, Ordering::Relaxed);
                self.disconnected = true;
            }
        }
    }
}

/// The queue length from which the periodic streams are dropped: three quarters of the queue (a lockstep simulation
/// runs faster than real time and its 500 Hz streams outrun a nice-19 writer; with one shared limit a goal arriving
/// at a full queue was dropped, 9 of 15 in a `kino eval` trial).
fn stream_limit(capacity: usize) -> usize {
    capacity - capacity / 4
}

fn poll_loop(
    cfg: RecorderConfig,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    tx: mpsc::SyncSender<(Sample, u64)>,
    ready: mpsc::SyncSender<Result<(), kino_bus::BusError>>,
) {
    lower_priority(&cfg);
    // iceoryx2 ports are single-threaded: the node and its readers live in this thread.
    let mut tap = match Tap::open(&cfg.root, &cfg.node_name) {
        Ok(t) => {
            let _ = ready.send(Ok(()));
            t
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let mut p = Poller {
        tx,
        stream_limit: stream_limit(cfg.queue_capacity),
        shared,
        seq: [SeqTrack::default(); RECORDED.len()],
        disconnected: false,
    };
    let mut last_cpu = Instant::now();
    // One more round after the stop request takes what arrived meanwhile.
    let mut last_round = false;
    let mut round_t = ipc_schemas::monotonic_ns();
    loop {
        let now = ipc_schemas::monotonic_ns();
        let gap = now.saturating_sub(round_t);
        round_t = now;
        p.shared.max_round_gap_ns.fetch_max(gap, Ordering::Relaxed);
        if gap > 2_000_000 {
            p.shared.long_round_gaps.fetch_add(1, Ordering::Relaxed);
        }
        tap.drain(|s| p.offer(s));
        if last_round || p.disconnected {
            break;
        }
        if stop.load(Ordering::SeqCst) {
            last_round = true;
            continue;
        }
        if last_cpu.elapsed() > Duration::from_millis(100) {
            p.shared
                .poller_cpu_ns
                .store(thread_cpu_ns(), Ordering::Relaxed);
            last_cpu = Instant::now();
        }
        std::thread::sleep(cfg.poll_period);
    }
    p.shared
        .poller_cpu_ns
        .store(thread_cpu_ns(), Ordering::Relaxed);
}

fn write_loop<W: Write + Seek>(
    cfg: &RecorderConfig,
    mut sink: Sink<W>,
    rx: mpsc::Receiver<(Sample, u64)>,
    shared: &Shared,
    path: &Path,
) -> Result<(), RecorderError> {
    lower_priority(cfg);
    let err = |e: mcap::McapError| RecorderError::Write {
        path: path.to_path_buf(),
        detail: chain(&e),
    };
    let mut last_flush = Instant::now();
    loop {
        let wait = cfg.flush_period.saturating_sub(last_flush.elapsed());
        match rx.recv_timeout(wait) {
            Ok((sample, recv_ns)) => {
                shared.queue_len.fetch_sub(1, Ordering::Relaxed);
                sink.write_sample(&sample, recv_ns).map_err(err)?;
                shared.messages.store(sink.messages, Ordering::Relaxed);
                shared
                    .payload_bytes
                    .store(sink.payload_bytes, Ordering::Relaxed);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= cfg.flush_period {
            let now = ipc_schemas::monotonic_ns();
            sink.write_stats(
                now,
                &shared.counts(),
                shared.queue_len.load(Ordering::Relaxed),
            )
            .map_err(err)?;
            sink.flush().map_err(err)?;
            shared
                .writer_cpu_ns
                .store(thread_cpu_ns(), Ordering::Relaxed);
            last_flush = Instant::now();
        }
    }
    let now = ipc_schemas::monotonic_ns();
    sink.write_stats(now, &shared.counts(), 0).map_err(err)?;
    shared.messages.store(sink.messages, Ordering::Relaxed);
    shared
        .payload_bytes
        .store(sink.payload_bytes, Ordering::Relaxed);
    let mut w = sink.finish().map_err(err)?;
    w.flush().map_err(|e| RecorderError::Write {
        path: path.to_path_buf(),
        detail: chain(&e),
    })?;
    shared
        .writer_cpu_ns
        .store(thread_cpu_ns(), Ordering::Relaxed);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_schemas::{Goal, RobotState};

    #[test]
    fn a_queue_full_of_robot_states_still_takes_every_goal() {
        let (tx, rx) = mpsc::sync_channel(8);
        let mut p = Poller {
            tx,
            stream_limit: stream_limit(8),
            shared: Arc::new(Shared::default()),
            seq: [SeqTrack::default(); RECORDED.len()],
            disconnected: false,
        };
        for _ in 0..20 {
            p.offer(Sample::RobotState(RobotState::default()));
        }
        for _ in 0..2 {
            p.offer(Sample::Goal(Goal::default()));
        }
        let counts = p.shared.counts();
        let rs = crate::sink::topic_index(ipc_schemas::Topic::RobotState).unwrap();
        let goal = crate::sink::topic_index(ipc_schemas::Topic::Goal).unwrap();
        assert_eq!(
            counts[rs].queue_drops, 14,
            "6 of 20 robot states fit under the streams' limit"
        );
        assert_eq!(counts[goal].queue_drops, 0);
        let queued: Vec<_> = rx.try_iter().map(|(s, _)| crate::sink::topic(&s)).collect();
        assert_eq!(queued.len(), 8);
        assert_eq!(
            queued[6..],
            [ipc_schemas::Topic::Goal, ipc_schemas::Topic::Goal]
        );
    }
}
