//! Helpers shared by the tests that run the Python Cyclone DDS peer (tests/peer/g1_peer.py).
#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The workspace root (two levels above this crate).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("workspace root")
}

/// The Python with the `cyclonedds` package: $KINO_PYTHON or the workspace venv. Missing → a failure that says
/// what to do, never a skip.
pub fn python() -> PathBuf {
    let p = std::env::var_os("KINO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".venv/bin/python"));
    assert!(
        p.exists(),
        "Python for the Cyclone DDS peer not found at {}: run tools/setup",
        p.display()
    );
    p
}

pub fn peer_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peer/g1_peer.py")
}

/// A DDS domain id for this test, unique per process and test so parallel runs do not hear each other.
pub fn domain(test_index: u32) -> u32 {
    // Domains 1..=230 (0 is the robot's); the PID spreads concurrent test processes, the index the tests of one.
    1 + (std::process::id()
        .wrapping_mul(13)
        .wrapping_add(test_index * 37))
        % 230
}

pub fn lo_config() -> String {
    kino_g1_bridge::dds::cyclone_config_xml("lo")
}

pub struct Peer {
    child: Child,
    log: PathBuf,
    _dir: TempDir,
}

pub struct PeerResult {
    pub summary: Value,
    pub records: Vec<Value>,
    pub stderr: String,
}

/// A temporary directory removed on drop.
pub struct TempDir(pub PathBuf);
impl TempDir {
    pub fn new(tag: &str) -> Self {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let d =
            std::env::temp_dir().join(format!("kino_g1_bridge_{tag}_{}_{n}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl Peer {
    /// Starts the peer on `domain` (loopback) with extra arguments.
    pub fn start(domain: u32, args: &[&str]) -> Self {
        let dir = TempDir::new("peer");
        let log = dir.0.join("commands.jsonl");
        let child = Command::new(python())
            .arg(peer_script())
            .args([
                "--domain",
                &domain.to_string(),
                "--log",
                log.to_str().unwrap(),
            ])
            .args(args)
            .env("CYCLONEDDS_URI", lo_config())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the Python peer");
        Self {
            child,
            log,
            _dir: dir,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for the peer to finish (it stops by itself) and reads its summary and per-command records.
    pub fn finish(mut self, timeout: Duration) -> PeerResult {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                let out = self.child.wait_with_output().unwrap();
                let stdout = String::from_utf8_lossy(&out.stdout).to_string();
                let stderr = String::from_utf8_lossy(&out.stderr).to_string();
                assert!(
                    status.success(),
                    "peer failed ({status}): {stderr}\n{stdout}"
                );
                let summary: Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
                    .unwrap_or_else(|e| {
                        panic!("peer summary is not JSON ({e}): {stdout}\n{stderr}")
                    });
                let text = std::fs::read_to_string(&self.log).unwrap_or_default();
                let records = text
                    .lines()
                    .map(|l| serde_json::from_str(l).unwrap())
                    .collect();
                return PeerResult {
                    summary,
                    records,
                    stderr,
                };
            }
            if start.elapsed() > timeout {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("peer did not stop within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl PeerResult {
    pub fn u64(&self, key: &str) -> u64 {
        self.summary[key]
            .as_u64()
            .unwrap_or_else(|| panic!("summary lacks {key}: {}", self.summary))
    }
    /// Every command the peer received had a correct CRC, the right type name and valid fields.
    pub fn assert_all_commands_valid(&self) {
        assert!(
            self.u64("commands") > 0,
            "peer received no commands: {}",
            self.summary
        );
        assert_eq!(
            self.u64("crc_bad"),
            0,
            "commands with a bad CRC: {}",
            self.summary
        );
        assert_eq!(
            self.u64("field_errors"),
            0,
            "commands with bad fields: {}",
            self.summary
        );
        assert_eq!(
            self.summary["type_names"],
            serde_json::json!(["unitree_hg::msg::dds_::LowCmd_"]),
            "rt/lowcmd writer type name: {}",
            self.summary
        );
    }
}

/// Whether a command the peer received is the bridge's own damping (no control sequence, the configured damping
/// kd of 8 on every joint).
pub fn is_bridge_damping(r: &Value) -> bool {
    r["damping"].as_bool().unwrap()
        && r["seq"].as_u64().unwrap() == 0
        && (0..kino_robot::NUM_JOINTS).all(|i| r["kd"][i].as_f64().unwrap() == 8.0)
}

/// Control went silent or died after its last command (the highest sequence the peer received): the bridge forwards
/// that command only while it is younger than `timeout_ms`, and the next command it writes is damping. Judged on
/// the bridge's own write stamps (Cyclone's source timestamps) and by order, not against a wall-clock deadline: a
/// host stall of the bridge's thread (this VM stalls vCPUs for 20–110 ms) delays every write alike and says
/// nothing about the rule. Returns the damping record and its delay after the last command's first write, ms
/// (nominally the timeout plus one 2 ms tick; `kino bench bridge` measures the bridge's timing).
pub fn assert_damping_follows_the_last_command<'a>(
    records: &'a [Value],
    timeout_ms: f64,
    ctx: &str,
) -> (&'a Value, f64) {
    let seq = |r: &Value| r["seq"].as_u64().unwrap();
    let src_t = |r: &Value| r["src_t"].as_u64().unwrap();
    let last_seq = records.iter().map(seq).max().expect("commands received");
    let last: Vec<&Value> = records.iter().filter(|r| seq(r) == last_seq).collect();
    let t_first = last.iter().map(|r| src_t(r)).min().unwrap();
    let t_end = last.iter().map(|r| src_t(r)).max().unwrap();
    // 1 ms for the bridge's age check and its write stamp to differ.
    let limit_ns = ((timeout_ms + 1.0) * 1e6) as u64;
    assert!(
        t_end - t_first <= limit_ns,
        "control's last command was still forwarded {:.2} ms after its first write (timeout {timeout_ms} ms)\n{ctx}",
        (t_end - t_first) as f64 / 1e6
    );
    let next = records
        .iter()
        .filter(|r| src_t(r) > t_end)
        .min_by_key(|r| src_t(r))
        .unwrap_or_else(|| panic!("nothing written after control's last command\n{ctx}"));
    assert!(
        is_bridge_damping(next),
        "the bridge's next command after control's last was not its damping: {next}\n{ctx}"
    );
    let gap_ms = (src_t(next) - t_first) as f64 / 1e6;
    // Loose: only a bridge that waits for something other than its own timer comes near it.
    assert!(
        gap_ms <= 250.0,
        "damping {gap_ms:.2} ms after control's last command\n{ctx}"
    );
    eprintln!(
        "damping {gap_ms:.2} ms after control's last command (nominal {timeout_ms} ms + one tick)"
    );
    (next, gap_ms)
}
