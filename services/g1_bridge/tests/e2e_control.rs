//! End to end: the Python Cyclone DDS peer plays the robot, the `g1_bridge` binary and the lead's `control` binary
//! talk over the real iceoryx2 bus under a test-unique root.
//!
//! `control` is found through $KINO_CONTROL_BIN or next to this crate's binaries in the target directory (built by
//! `cargo build -p kino_control`, which `cargo test --workspace` does); missing is a failure, not a skip.
// Joint loops index several parallel per-joint arrays (command, limits, record) at once.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use kino_robot::{JOINTS, NUM_JOINTS};
use serde_json::Value;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bridge_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_g1_bridge"))
}

fn control_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("KINO_CONTROL_BIN") {
        return PathBuf::from(p);
    }
    let dir = bridge_bin().parent().unwrap().to_path_buf();
    let p = dir.join("control");
    assert!(
        p.exists(),
        "the control binary is not at {}: build it with `cargo build -p kino_control` (same CARGO_TARGET_DIR) or set \
         KINO_CONTROL_BIN",
        p.display()
    );
    p
}

/// A child process killed (SIGKILL) and reaped if the test ends early.
struct Proc(Option<Child>);
impl Proc {
    fn spawn(name: &'static str, cmd: &mut Command) -> Self {
        let c = cmd
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Self(Some(c))
    }
    fn kill9(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill(); // SIGKILL on Unix
        }
    }
    /// Waits for exit (the processes stop by themselves) and returns stderr.
    fn finish(mut self, timeout: Duration) -> (Option<i32>, String) {
        let mut c = self.0.take().unwrap();
        let start = Instant::now();
        while c.try_wait().unwrap().is_none() {
            if start.elapsed() > timeout {
                let _ = c.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = c.wait_with_output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    }
}
impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn root(tag: &str) -> String {
    format!("g1b_{tag}_{}", std::process::id())
}

fn start_bridge(domain: u32, root: &str, seconds: f64) -> Proc {
    Proc::spawn(
        "g1_bridge",
        Command::new(bridge_bin()).args([
            "--domain",
            &domain.to_string(),
            "--interface",
            "lo",
            "--bus-root",
            root,
            "--trace",
            "--startup-timeout-s",
            "20",
            "--duration-s",
            &seconds.to_string(),
        ]),
    )
}

fn start_control(root: &str, seconds: f64, extra: &[&str]) -> Proc {
    Proc::spawn(
        "control",
        Command::new(control_bin())
            .args([
                "--root",
                root,
                "--priority",
                "0",
                "--no-mlock",
                "--seconds",
                &seconds.to_string(),
            ])
            .args(extra),
    )
}

fn f(v: &Value) -> f32 {
    v.as_f64().unwrap() as f32
}

fn forwarded(res: &PeerResult) -> Vec<&Value> {
    res.records
        .iter()
        .filter(|r| r["seq"].as_u64().unwrap() != 0)
        .collect()
}

#[test]
fn bridge_with_control_in_stand_up_mode_passes_end_to_end() {
    let d = domain(11);
    let r = root("stand");
    // This VM stalls the Python peer for tens of ms at times; control's own staleness limit would restart the
    // stand-up each time. A tolerant control (200 ms) lets the 1 s stand-up complete; the bridge's limits are unchanged.
    let dir = TempDir::new("control_cfg");
    let cfg = dir.0.join("control.toml");
    std::fs::write(&cfg, "state_stale_ms = 200.0\nstandup_seconds = 1.0\n").unwrap();
    let control = start_control(&r, 9.0, &["--config", cfg.to_str().unwrap()]);
    let bridge = start_bridge(d, &r, 9.0);
    let res = Peer::start(d, &["--duration", "7.5"]).finish(Duration::from_secs(40));
    let (_, bridge_log) = bridge.finish(Duration::from_secs(15));
    let (_, control_log) = control.finish(Duration::from_secs(15));
    res.assert_all_commands_valid();
    let fwd = forwarded(&res);
    assert!(
        fwd.len() * 2 >= res.records.len(),
        "{} of {} forwarded\n{bridge_log}\n{control_log}",
        fwd.len(),
        res.records.len()
    );
    // Control damps until its first fresh state, then stands up: its stiff commands carry the hold gains, and after
    // the stand-up the targets are the default pose.
    let stand: Vec<_> = fwd.iter().filter(|r| f(&r["kp"][0]) != 0.0).collect();
    assert!(
        stand.len() * 5 >= res.records.len() * 2,
        "{} stand-up commands of {}\n{control_log}",
        stand.len(),
        res.records.len()
    );
    for r in &stand {
        for i in 0..NUM_JOINTS {
            assert_eq!(f(&r["kp"][i]), JOINTS[i].hold_kp as f32);
            assert_eq!(f(&r["kd"][i]), JOINTS[i].hold_kd as f32);
        }
    }
    let last = stand.last().unwrap();
    for i in 0..NUM_JOINTS {
        assert!(
            (f(&last["q"][i]) - JOINTS[i].default_q as f32).abs() < 1e-4,
            "joint {i}: {}",
            last["q"][i]
        );
    }
    assert!(bridge_log.contains("robot found"), "{bridge_log}");
}

#[test]
fn bridge_with_control_in_damping_mode_forwards_control_damping() {
    let d = domain(12);
    let r = root("damp");
    let control = start_control(&r, 7.0, &["--no-standup"]);
    let bridge = start_bridge(d, &r, 7.0);
    let res = Peer::start(d, &["--duration", "5.5"]).finish(Duration::from_secs(40));
    let (_, bridge_log) = bridge.finish(Duration::from_secs(15));
    let (_, control_log) = control.finish(Duration::from_secs(15));
    res.assert_all_commands_valid();
    let fwd = forwarded(&res);
    assert!(
        fwd.len() * 2 >= res.records.len(),
        "{} of {}\n{bridge_log}\n{control_log}",
        fwd.len(),
        res.records.len()
    );
    for r in &fwd {
        for i in 0..NUM_JOINTS {
            assert_eq!(f(&r["kp"][i]), 0.0, "damping has no position gain");
            assert_eq!(
                f(&r["kd"][i]),
                JOINTS[i].hold_kd as f32,
                "control's damping kd (joint table hold kd)"
            );
            assert_eq!(f(&r["tau"][i]), 0.0);
        }
    }
}

#[test]
fn kill_9_of_control_makes_the_bridge_damp_once_its_last_command_times_out() {
    let d = domain(13);
    let r = root("kill");
    let mut control = start_control(&r, 30.0, &[]);
    let bridge = start_bridge(d, &r, 8.0);
    let peer = Peer::start(d, &["--duration", "6.5"]);
    // Kill once control's commands have been flowing for a while (discovery ≈ 1.5 s, then ~2 s of commands).
    std::thread::sleep(Duration::from_millis(4000));
    control.kill9();
    let res = peer.finish(Duration::from_secs(40));
    let (_, bridge_log) = bridge.finish(Duration::from_secs(15));
    let _ = control.finish(Duration::from_secs(5));
    res.assert_all_commands_valid();
    // Writer-side source timestamps: the peer's own scheduling stalls do not count against the bridge.
    let last_seq = res
        .records
        .iter()
        .map(|r| r["seq"].as_u64().unwrap())
        .max()
        .unwrap();
    assert!(
        last_seq > 100,
        "control's commands were forwarded before the kill: {bridge_log}"
    );
    // The bridge runs with its default configuration: a 6 ms command timeout.
    let timeout_ms = kino_g1_bridge::config::BridgeConfig::default()
        .safety
        .command_timeout_ms;
    let (damp, _) = assert_damping_follows_the_last_command(&res.records, timeout_ms, &bridge_log);
    let after: Vec<_> = res
        .records
        .iter()
        .filter(|r| r["src_t"].as_u64().unwrap() > damp["src_t"].as_u64().unwrap())
        .collect();
    assert!(
        after.iter().all(|r| r["seq"].as_u64().unwrap() == 0),
        "nothing from the dead control afterwards"
    );
    assert!(
        bridge_log.contains("control dead or silent"),
        "{bridge_log}"
    );
}
