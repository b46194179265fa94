//! `kino up` records by default: it adds a `recorder` process writing <run-dir>/recording.mcap, prints the path at
//! start-up, and on SIGINT the recorder finishes a valid MCAP file (with a summary) holding the robot state.
//! `--no-record` writes no recording, and a launch file with a recorder of its own gets no second one.
//!
//! The process binaries (sim, control, recorder) are found next to the `kino` binary, as `kino up` finds them.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use ipc_schemas::Topic;
use kino_recorder::read;
use rt_tests::write_launch;

fn kino() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_kino"))
}

fn need_binaries() {
    let dir = kino().parent().unwrap().to_path_buf();
    for b in ["sim", "control", "recorder"] {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: build the workspace first (cargo build --release --workspace)",
            dir.join(b).display()
        );
    }
}

/// A private bus root and scratch directory.
fn scratch(tag: &str) -> (String, PathBuf) {
    let root = rt_tests::unique_root(tag);
    let dir = std::env::temp_dir().join(&root);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    (root, dir)
}

/// `kino up` with its stderr read line by line on a thread: the lines arrive on the channel and are kept.
struct Up {
    child: Child,
    lines: mpsc::Receiver<String>,
    all: Arc<Mutex<String>>,
}

impl Up {
    fn start(args: &[&str]) -> Self {
        let mut child = Command::new(kino())
            .arg("up")
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        let all = Arc::new(Mutex::new(String::new()));
        let keep = all.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                keep.lock().unwrap().push_str(&format!("{line}\n"));
                let _ = tx.send(line);
            }
        });
        Self { child, lines, all }
    }

    fn output(&self) -> String {
        self.all.lock().unwrap().clone()
    }

    /// The first line containing `needle`, within `timeout`.
    fn wait_line(&self, needle: &str, timeout: Duration) -> Option<String> {
        let t0 = Instant::now();
        while let Some(left) = timeout.checked_sub(t0.elapsed()) {
            match self.lines.recv_timeout(left) {
                Ok(l) if l.contains(needle) => return Some(l),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
        None
    }

    fn wait_exit(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                // Let the reader thread take the last lines.
                std::thread::sleep(Duration::from_millis(100));
                return s;
            }
            if t0.elapsed() > timeout {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "kino up did not exit within {timeout:?}; its output:\n{}",
                    self.output()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd.filter_map(|e| e.ok()) {
        let p = e.path();
        if p.is_dir() {
            out.extend(mcap_files(&p));
        } else if p.extension().is_some_and(|x| x == "mcap") {
            out.push(p);
        }
    }
    out
}

#[test]
fn kino_up_records_by_default_and_finishes_the_file_on_sigint() {
    need_binaries();
    let (root, dir) = scratch("up-rec");
    let launch = write_launch(&dir, &root, "");
    let run_dir = dir.join("run");
    let logs = dir.join("logs");
    let mut up = Up::start(&[
        launch.to_str().unwrap(),
        "--run-dir",
        run_dir.to_str().unwrap(),
        "--log-dir",
        logs.to_str().unwrap(),
        // A safety net: the run ends by itself should the SIGINT get lost.
        "--seconds",
        "15",
    ]);
    let line = up
        .wait_line("recording to ", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("no recording path printed:\n{}", up.output()));
    let path = PathBuf::from(line.split("recording to ").nth(1).unwrap().trim());
    assert_eq!(path, run_dir.join("recording.mcap"));
    up.wait_line("started control", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("control never started:\n{}", up.output()));
    std::thread::sleep(Duration::from_secs(3));
    kino_launch::child::signal(up.child.id(), kino_launch::child::Signal::SIGINT)
        .expect("SIGINT to kino up");
    let status = up.wait_exit(Duration::from_secs(10));
    let out = up.output();
    assert!(status.success(), "kino up exited with {status}:\n{out}");
    assert!(
        out.contains("finished cleanly"),
        "the recording was not finished cleanly:\n{out}"
    );
    assert!(path.is_file(), "{} does not exist:\n{out}", path.display());

    let report = read::inspect(&path).unwrap();
    assert!(report.has_summary, "no MCAP summary: {report:?}");
    assert!(report.error.is_none(), "{report:?}");
    let state = report
        .topics
        .iter()
        .find(|t| t.topic == "/robot_state")
        .unwrap_or_else(|| panic!("no /robot_state channel: {:?}", report.topics));
    // About 3 s of a 500 Hz topic; a loaded machine may record fewer, never none.
    assert!(state.count > 100, "{state:?}");
    assert!(
        report.metadata["kino.recording"]["root"] == root,
        "{:?}",
        report.metadata
    );
    let msgs = read::bus_messages(&path, Some(&[Topic::RobotState])).unwrap();
    assert!(!msgs.is_empty());
    assert!(msgs.len() as u64 <= state.count);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kino_up_no_record_writes_no_recording() {
    need_binaries();
    let (root, dir) = scratch("up-norec");
    let launch = write_launch(&dir, &root, "");
    let run_dir = dir.join("run");
    let logs = dir.join("logs");
    let state_file = dir.join("state.json");
    let mut up = Up::start(&[
        launch.to_str().unwrap(),
        "--no-record",
        "--run-dir",
        run_dir.to_str().unwrap(),
        "--log-dir",
        logs.to_str().unwrap(),
        "--state-file",
        state_file.to_str().unwrap(),
        "--seconds",
        "2",
    ]);
    let status = up.wait_exit(Duration::from_secs(15));
    let out = up.output();
    assert!(status.success(), "kino up exited with {status}:\n{out}");
    assert!(!out.contains("recording to"), "{out}");
    assert!(mcap_files(&dir).is_empty(), "{:?}\n{out}", mcap_files(&dir));
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    let kinds: Vec<&str> = table
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["sim", "control"], "{table}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kino_up_adds_no_second_recorder_to_a_launch_file_that_has_one() {
    need_binaries();
    let (root, dir) = scratch("up-ownrec");
    let own = dir.join("own");
    let extra = format!(
        r#"
[[process]]
name = "rec"
kind = "recorder"
args = ["--out", "{}"]
"#,
        own.display()
    );
    let launch = write_launch(&dir, &root, &extra);
    let run_dir = dir.join("run");
    let state_file = dir.join("state.json");
    let mut up = Up::start(&[
        launch.to_str().unwrap(),
        "--run-dir",
        run_dir.to_str().unwrap(),
        "--log-dir",
        dir.join("logs").to_str().unwrap(),
        "--state-file",
        state_file.to_str().unwrap(),
        "--seconds",
        "2",
    ]);
    let status = up.wait_exit(Duration::from_secs(15));
    let out = up.output();
    assert!(status.success(), "kino up exited with {status}:\n{out}");
    assert!(out.contains("records the run itself"), "{out}");
    assert!(mcap_files(&run_dir).is_empty(), "{out}");
    assert_eq!(mcap_files(&own).len(), 1, "{out}");
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    let recorders = table
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["kind"] == "recorder")
        .count();
    assert_eq!(recorders, 1, "{table}");
    let _ = std::fs::remove_dir_all(&dir);
}
