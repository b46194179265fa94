//! `kino bench recorder`, throughput half (moved from `kino_recorder`): how much the recorder absorbs. A publisher thread plays the system's topics at
//! `multiplier` × their real rates (500 Hz state and command, 50 Hz status and goal, 30 Hz object, 1 Hz planner
//! records) into a recorder on a private bus root; the report gives sustained bus samples/s and MB/s recorded,
//! samples lost (overwritten on the bus before the recorder polled, or dropped at its queue) and the recorder's
//! CPU share.

use ipc_schemas::{ControlStatus, Goal, JointCommand, ObjectState, PlannerLog, RobotState, Text};
use kino_bus::Bus;
use kino_recorder::recorder::{spawn, RecorderConfig, RecorderError};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The real rates of the recorded topics, Hz.
pub const REAL_RATES: [(&str, f64); 6] = [
    ("robot_state", 500.0),
    ("joint_command", 500.0),
    ("control_status", 50.0),
    ("goal", 50.0),
    ("object_state", 30.0),
    ("planner_log", 1.0),
];

#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub multiplier: f64,
    pub duration: Duration,
    pub out_dir: PathBuf,
    pub root: String,
    /// Keep the recording (default: deleted after measuring).
    pub keep: bool,
}

impl BenchConfig {
    pub fn new(multiplier: f64, duration: Duration) -> Self {
        Self {
            multiplier,
            duration,
            out_dir: std::env::temp_dir()
                .join(format!("kino-bench-recorder-{}", std::process::id())),
            root: format!("bench-rec-{}", std::process::id()),
            keep: false,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    pub multiplier: f64,
    pub duration_s: f64,
    pub rates_hz: BTreeMap<String, f64>,
    pub published: BTreeMap<String, u64>,
    pub recorded: BTreeMap<String, u64>,
    /// Samples overwritten on the bus before the recorder polled them (sequence gaps).
    pub missed: u64,
    /// Samples dropped at the recorder's queue.
    pub queue_drops: u64,
    /// Longest time the poller did not run between two rounds, ms, and the rounds that came more than 2 ms late:
    /// latest-value samples are lost only while the poller is not running (on this VM: when the host stalls its
    /// vCPU), so these say where the `missed` count comes from.
    pub poller_max_round_gap_ms: f64,
    pub poller_long_round_gaps: u64,
    /// (missed + queue drops) / published.
    pub loss_fraction: f64,
    /// Bus samples the recorder absorbed per second.
    pub messages_per_s: f64,
    /// MCAP messages written per second (bus samples plus derived channels).
    pub mcap_messages_per_s: f64,
    /// Uncompressed MB/s written into the MCAP, and compressed MB/s reaching the file.
    pub payload_mb_per_s: f64,
    pub file_mb_per_s: f64,
    pub file_bytes: u64,
    /// CPU time of the recorder's threads / wall time (1.0 = one core busy).
    pub cpu_share: f64,
    pub poller_cpu_share: f64,
    pub writer_cpu_share: f64,
    pub path: Option<PathBuf>,
}

fn publish_load(
    root: String,
    multiplier: f64,
    duration: Duration,
    stop: Arc<AtomicBool>,
) -> Result<BTreeMap<String, u64>, kino_bus::BusError> {
    let bus = Bus::new(
        &root,
        &format!("bench-pub-{}", std::process::id()),
        ipc_schemas::source::TEST,
    )?;
    let mut state = bus.publisher::<RobotState>()?;
    let mut cmd = bus.publisher::<JointCommand>()?;
    let mut status = bus.publisher::<ControlStatus>()?;
    let mut goal = bus.publisher::<Goal>()?;
    let mut object = bus.publisher::<ObjectState>()?;
    let mut log = bus.publisher::<PlannerLog>()?;
    let mut counts = [0u64; REAL_RATES.len()];
    let mut ticks = [0u64; REAL_RATES.len()];
    let start = Instant::now();
    while start.elapsed() < duration && !stop.load(Ordering::Relaxed) {
        let t = start.elapsed().as_secs_f64();
        for (i, (_, hz)) in REAL_RATES.iter().enumerate() {
            let due = (t * hz * multiplier) as u64 + 1;
            // Like the control loop: a late publisher skips the missed ticks instead of bursting them (a burst
            // into a latest-value channel would overwrite itself and count as the recorder's loss).
            if ticks[i] < due {
                ticks[i] = due;
                counts[i] += 1;
                let k = counts[i] as f32;
                let r = match i {
                    0 => {
                        let mut s = RobotState {
                            tick: counts[0],
                            ..Default::default()
                        };
                        for j in 0..29 {
                            s.q[j] = (k * 0.002 + j as f32).sin() * 0.5;
                            s.dq[j] = (k * 0.002 + j as f32).cos();
                            s.tau[j] = j as f32 * 0.1;
                        }
                        s.root_pos = [k * 1e-4, 0.0, 0.78];
                        s.root_quat = ipc_schemas::QUAT_IDENTITY;
                        state.publish(&s)
                    }
                    1 => {
                        let mut c = JointCommand {
                            state_seq: counts[0],
                            mode: 4,
                            ..Default::default()
                        };
                        for j in 0..29 {
                            c.q[j] = (k * 0.002 + j as f32).sin() * 0.5;
                            c.kp[j] = 100.0;
                            c.kd[j] = 2.0;
                        }
                        cmd.publish(&c)
                    }
                    2 => status.publish(&ControlStatus {
                        ticks: counts[0],
                        wake_p50_us: 40.0 + (k * 0.1).sin(),
                        mode: 4,
                        ..Default::default()
                    }),
                    3 => goal.publish(&Goal {
                        goal_id: 1 + counts[3] / 100,
                        root_pos: [1.0, 0.5, 0.78],
                        root_quat: ipc_schemas::QUAT_IDENTITY,
                        ..Default::default()
                    }),
                    4 => object.publish(&ObjectState {
                        pos: [1.2, 0.5, 0.8],
                        quat: ipc_schemas::QUAT_IDENTITY,
                        half_extents: [0.15, 0.1, 0.1],
                        valid: 1,
                        ..Default::default()
                    }),
                    _ => {
                        let json = format!("{{\"event\":\"bench\",\"n\":{}}}", counts[5]);
                        let m = PlannerLog {
                            json: Text::new(&json).expect("short record"),
                            ..Default::default()
                        };
                        log.publish(&m)
                    }
                };
                r?;
            }
        }
        std::thread::sleep(Duration::from_micros(50));
    }
    Ok(REAL_RATES
        .iter()
        .zip(counts)
        .map(|((n, _), c)| (n.to_string(), c))
        .collect())
}

/// Runs the benchmark.
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, RecorderError> {
    let rec_cfg = RecorderConfig::new(&cfg.root, &cfg.out_dir);
    let rec = spawn(rec_cfg)?;
    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (root, m, d, stop) = (cfg.root.clone(), cfg.multiplier, cfg.duration, stop.clone());
        std::thread::spawn(move || publish_load(root, m, d, stop))
    };
    let start = Instant::now();
    let published = publisher
        .join()
        .map_err(|_| RecorderError::Thread("publisher panicked".into()))?
        .map_err(RecorderError::Bus)?;
    // Let the recorder drain what is queued before it stops.
    std::thread::sleep(Duration::from_millis(50));
    let wall = start.elapsed().as_secs_f64();
    let summary = rec.stop()?;
    let st = &summary.stats;
    let recorded: BTreeMap<String, u64> = REAL_RATES
        .iter()
        .map(|(n, _)| {
            (
                n.to_string(),
                st.topics.get(*n).map(|c| c.received).unwrap_or(0),
            )
        })
        .collect();
    let missed: u64 = st.topics.values().map(|c| c.missed).sum();
    let queue_drops: u64 = st.topics.values().map(|c| c.queue_drops).sum();
    let total_pub: u64 = published.values().sum();
    let total_rec: u64 = recorded.values().sum();
    let cpu = (st.poller_cpu_ns + st.writer_cpu_ns) as f64 / 1e9;
    let path = summary.path.clone();
    let file_bytes = std::fs::metadata(&path)
        .map(|m| m.len())
        .unwrap_or(st.file_bytes);
    if !cfg.keep {
        let _ = std::fs::remove_file(&path);
        let _ = std::fs::remove_dir(&cfg.out_dir);
    }
    Ok(BenchReport {
        multiplier: cfg.multiplier,
        duration_s: wall,
        rates_hz: REAL_RATES
            .iter()
            .map(|(n, hz)| (n.to_string(), hz * cfg.multiplier))
            .collect(),
        published,
        recorded,
        missed,
        queue_drops,
        poller_max_round_gap_ms: st.max_round_gap_ns as f64 / 1e6,
        poller_long_round_gaps: st.long_round_gaps,
        loss_fraction: if total_pub > 0 {
            (missed + queue_drops) as f64 / total_pub as f64
        } else {
            0.0
        },
        messages_per_s: total_rec as f64 / wall,
        mcap_messages_per_s: st.messages as f64 / wall,
        payload_mb_per_s: st.payload_bytes as f64 / 1e6 / wall,
        file_mb_per_s: file_bytes as f64 / 1e6 / wall,
        file_bytes,
        cpu_share: cpu / wall,
        poller_cpu_share: st.poller_cpu_ns as f64 / 1e9 / wall,
        writer_cpu_share: st.writer_cpu_ns as f64 / 1e9 / wall,
        path: cfg.keep.then_some(path),
    })
}
