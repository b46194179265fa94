//! The bridge against a real Cyclone DDS peer (PyPI `cyclonedds`, tests/peer/g1_peer.py) playing the robot on
//! loopback, with an in-process stand-in for the bus so the safety behaviour can be provoked precisely: a control
//! that answers every poll with a fresh command, and one that falls silent. (The end-to-end run with the real
//! `control` process and bus is in tests/e2e_control.rs.)
// Joint loops index several parallel per-joint arrays (command, limits, record) at once.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use ipc_schemas::{monotonic_ns, state_flags, ControlMode, JointCommand, RobotState};
use kino_g1_bridge::bridge::{Bridge, BridgeError, BridgeStats, BusPort};
use kino_g1_bridge::config::BridgeConfig;
use kino_g1_bridge::dds::DdsTransport;
use kino_robot::{JOINTS, NUM_JOINTS};
use serde_json::Value;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

#[derive(Default)]
struct FakeShared {
    /// Once set (CLOCK_MONOTONIC ns), the fake control stops producing new commands.
    silent_after_ns: Option<u64>,
    states: Vec<RobotState>,
}

/// A stand-in for the bus: a control that produces a fresh stand-up command at every poll (until told to fall
/// silent, after which it keeps offering its last command with its old stamp), and a recorder of robot states.
struct FakeBus {
    shared: Arc<Mutex<FakeShared>>,
    last: Option<JointCommand>,
    seq: u64,
}

fn stand_command() -> JointCommand {
    let mut c = JointCommand {
        mode: ControlMode::StandUp as u32,
        ..Default::default()
    };
    for i in 0..NUM_JOINTS {
        c.q[i] = JOINTS[i].default_q as f32;
        c.kp[i] = JOINTS[i].hold_kp as f32;
        c.kd[i] = JOINTS[i].hold_kd as f32;
    }
    c
}

impl BusPort for FakeBus {
    fn publish_state(&mut self, state: &RobotState) -> Result<(), BridgeError> {
        self.shared.lock().unwrap().states.push(*state);
        Ok(())
    }
    fn latest_command(&mut self) -> Option<JointCommand> {
        let now = monotonic_ns();
        let silent = self
            .shared
            .lock()
            .unwrap()
            .silent_after_ns
            .is_some_and(|t| now >= t);
        if !silent {
            self.seq += 1;
            let mut c = stand_command();
            c.header.seq = self.seq;
            c.header.stamp_ns = now;
            self.last = Some(c);
        }
        self.last
    }
}

struct Running {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<(Result<BridgeStats, BridgeError>, Vec<String>)>,
    shared: Arc<Mutex<FakeShared>>,
}

fn test_config(domain: u32) -> BridgeConfig {
    let mut cfg = BridgeConfig::default();
    cfg.dds.domain_id = domain;
    cfg.dds.interface = Some("lo".into());
    cfg.safety.trace_in_reserve = true;
    cfg
}

fn start_bridge(cfg: BridgeConfig, startup: Duration) -> Running {
    let stop = Arc::new(AtomicBool::new(false));
    let shared = Arc::new(Mutex::new(FakeShared::default()));
    let dds = DdsTransport::new(&cfg.dds).expect("DDS participant");
    let bus = FakeBus {
        shared: shared.clone(),
        last: None,
        seq: 0,
    };
    let stop2 = stop.clone();
    let handle = std::thread::spawn(move || {
        let log = Arc::new(Mutex::new(Vec::<String>::new()));
        let l2 = log.clone();
        let mut b = Bridge::new(
            cfg,
            dds,
            bus,
            Box::new(move |m| l2.lock().unwrap().push(m.to_string())),
        );
        let r = b
            .wait_for_robot(Some(startup), &stop2)
            .and_then(|_| b.run(&stop2, Duration::from_millis(20)));
        let lines = log.lock().unwrap().clone();
        (r, lines)
    });
    Running {
        stop,
        handle,
        shared,
    }
}

impl Running {
    fn finish(
        self,
    ) -> (
        Result<BridgeStats, BridgeError>,
        Vec<String>,
        Vec<RobotState>,
    ) {
        self.stop.store(true, Ordering::Relaxed);
        let (r, log) = self.handle.join().unwrap();
        let states = std::mem::take(&mut self.shared.lock().unwrap().states);
        (r, log, states)
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// Time of a record relative to the peer's first LowState, seconds.
fn since(r: &Value, res: &PeerResult) -> f64 {
    (r["t"].as_u64().unwrap() as f64 - res.summary["state_start_ns"].as_u64().unwrap() as f64) / 1e9
}

/// A forwarded command (not damping) with control's stand-up targets.
fn is_forwarded_stand(r: &Value) -> bool {
    !r["damping"].as_bool().unwrap()
        && r["seq"].as_u64().unwrap() != 0
        && (0..NUM_JOINTS).all(|i| {
            f(&r["q"][i]) == (JOINTS[i].default_q as f32) as f64
                && f(&r["kp"][i]) == (JOINTS[i].hold_kp as f32) as f64
        })
}

#[test]
fn bridge_forwards_control_commands_and_publishes_the_lowstate_it_receives() {
    let d = domain(1);
    let run = start_bridge(test_config(d), Duration::from_secs(20));
    let res = Peer::start(d, &["--duration", "4.0"]).finish(Duration::from_secs(30));
    let (r, log, states) = run.finish();
    let stats = r.expect("bridge ran");
    res.assert_all_commands_valid();
    let fwd = res.records.iter().filter(|r| is_forwarded_stand(r)).count();
    assert!(
        fwd * 10 >= res.records.len() * 8,
        "only {fwd} of {} commands forwarded control's targets; log {log:?}",
        res.records.len()
    );
    // One command per LowState (plus timer sends during gaps): the peer saw about as many as it sent.
    assert!(
        stats.lowcmd_sent as f64 >= 0.8 * stats.lowstate_ok as f64,
        "{stats:?}"
    );
    assert_eq!(stats.lowstate_bad_crc, 0);

    // The robot state on the bus is exactly what the peer sent, per SDK index (see make_state in the peer).
    assert!(
        states.len() as u64 >= stats.lowstate_ok.min(100),
        "{} states for {stats:?}",
        states.len()
    );
    for s in &states {
        let k = (s.tick % 1000) as f32;
        assert_eq!(
            s.imu_quat,
            [(0.9f64 + 1e-5 * k as f64) as f32, 0.01, -0.02, 0.03],
            "tick {}",
            s.tick
        );
        assert_eq!(
            s.base_ang_vel,
            [0.1, -0.2, (0.3f64 + 1e-4 * k as f64) as f32]
        );
        assert_eq!(s.accel, [0.05, -0.04, 9.81]);
        for j in 0..NUM_JOINTS {
            assert_eq!(
                s.q[j],
                (0.01 * j as f64 - 0.1 + 1e-6 * k as f64) as f32,
                "q[{j}] tick {}",
                s.tick
            );
            assert_eq!(s.dq[j], (-0.002 * j as f64) as f32);
            assert_eq!(s.tau[j], (0.1 * j as f64 - 1.0) as f32);
        }
        assert_eq!(
            s.flags & state_flags::HAS_TORSO_IMU,
            0,
            "no rt/secondary_imu was published"
        );
        let g = s.projected_gravity;
        assert!(((g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt() - 1.0).abs() < 1e-5);
        assert!(
            g[2] < -0.9,
            "nearly upright pelvis: gravity points down the body z axis, got {g:?}"
        );
    }
    // The trace ties every forwarded command to a LowState tick the peer had sent.
    let max_tick = res.u64("lowstate_sent");
    assert!(res
        .records
        .iter()
        .all(|r| r["tick"].as_u64().unwrap() < max_tick));
}

#[test]
fn bridge_forwards_a_silent_controls_last_command_only_until_its_timeout_then_damps() {
    let d = domain(2);
    let run = start_bridge(test_config(d), Duration::from_secs(20));
    let peer = Peer::start(d, &["--duration", "5.0"]);
    // Fall silent once about 1 s of LowState has gone through the bridge.
    let t0 = std::time::Instant::now();
    while run.shared.lock().unwrap().states.len() < 500 && t0.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(10));
    }
    run.shared.lock().unwrap().silent_after_ns = Some(monotonic_ns());
    let res = peer.finish(Duration::from_secs(30));
    let (r, log, _) = run.finish();
    r.expect("bridge ran");
    res.assert_all_commands_valid();
    // The writer-side source timestamps Cyclone delivers with each sample: a stall of the Python peer's own
    // scheduling does not count against the bridge.
    let timeout_ms = test_config(d).safety.command_timeout_ms;
    let (damp, _) =
        assert_damping_follows_the_last_command(&res.records, timeout_ms, &format!("{log:?}"));
    // And it stays damped: nothing but damping written after that point (writer-side timestamps again: under load
    // the peer received a command control had written before the damping after it, and that is no fault).
    let after: Vec<_> = res
        .records
        .iter()
        .filter(|r| r["src_t"].as_u64().unwrap() >= damp["src_t"].as_u64().unwrap())
        .collect();
    assert!(
        after.len() > 50 && after.iter().all(|r| is_bridge_damping(r)),
        "{} commands after",
        after.len()
    );
    assert!(
        log.iter().any(|l| l.contains("control dead or silent")),
        "the bridge says why: {log:?}"
    );
}

#[test]
fn bridge_goes_to_damping_and_says_why_when_lowstate_stops() {
    let d = domain(3);
    let run = start_bridge(test_config(d), Duration::from_secs(20));
    let res = Peer::start(d, &["--duration", "4.0", "--stop-lowstate-after", "1.5"])
        .finish(Duration::from_secs(30));
    let (r, log, _) = run.finish();
    r.expect("bridge ran");
    res.assert_all_commands_valid();
    // Writer-side timestamps (CLOCK_REALTIME on both ends), so the peer's own scheduling stalls do not count.
    let stopped = res.summary["lowstate_stopped_at_realtime"]
        .as_u64()
        .expect("peer stopped its LowState");
    let after: Vec<_> = res
        .records
        .iter()
        .filter(|r| r["src_t"].as_u64().unwrap() > stopped)
        .collect();
    let first_damp = after
        .iter()
        .find(|r| is_bridge_damping(r))
        .expect("damping after the LowState stopped");
    let delay_ms = (first_damp["src_t"].as_u64().unwrap() - stopped) as f64 / 1e6;
    // lowstate_timeout 10 ms + one 2 ms fallback tick, with slack for the peer's own scheduling.
    assert!(
        delay_ms < 40.0,
        "damping {delay_ms:.1} ms after the last LowState"
    );
    // The fallback timer keeps damping flowing though no LowState arrives, until the peer stops listening ~1 s
    // later. Judged on the bridge's own write stamps: the peer (pure-Python CRC per sample, a 64-deep queue) drops
    // samples when the host is busy, so how many arrive says more about the peer than about the bridge; the newest
    // 64 always arrive, so the span of what was sent does not depend on the peer keeping up.
    let late: Vec<_> = after
        .iter()
        .filter(|r| r["t"].as_u64().unwrap() >= first_damp["t"].as_u64().unwrap())
        .collect();
    let last_src = late.iter().map(|r| r["src_t"].as_u64().unwrap()).max();
    let span_s = (last_src.unwrap() - stopped) as f64 / 1e9;
    assert!(
        late.len() > 50 && span_s >= 0.7,
        "{} damping commands received, the last sent {span_s:.2} s after the LowState stopped",
        late.len()
    );
    assert!(late.iter().all(|r| is_bridge_damping(r)));
    assert!(
        log.iter().any(|l| l.contains("no valid LowState for")),
        "the bridge says why: {log:?}"
    );
}

#[test]
fn lowstate_frames_with_a_bad_crc_are_counted_and_never_reach_the_bus() {
    let d = domain(4);
    let run = start_bridge(test_config(d), Duration::from_secs(20));
    let res = Peer::start(d, &["--duration", "3.5", "--bad-crc-every", "4"])
        .finish(Duration::from_secs(30));
    let (r, log, states) = run.finish();
    let stats = r.expect("bridge ran");
    res.assert_all_commands_valid();
    assert!(stats.lowstate_bad_crc > 50, "{stats:?}");
    assert!(stats.lowstate_bad_crc <= res.u64("lowstate_bad_crc_sent"));
    assert!(!states.is_empty());
    assert!(
        states.iter().all(|s| s.tick % 4 != 3),
        "a corrupted frame reached the bus"
    );
    assert!(log.iter().any(|l| l.contains("bad CRC")), "{log:?}");
}

#[test]
fn the_remote_estop_latches_damping_until_released_on_purpose() {
    let d = domain(5);
    let run = start_bridge(test_config(d), Duration::from_secs(20));
    // L2+B (bits 5 and 9) held 1.0–1.2 s; nothing until 2.0 s; L1+start (bits 1 and 2) 2.0–2.2 s.
    let res = Peer::start(
        d,
        &[
            "--duration",
            "5.0",
            "--buttons",
            "1.0:1.2:0x220,2.0:2.2:0x6",
        ],
    )
    .finish(Duration::from_secs(30));
    let (r, log, _) = run.finish();
    let stats = r.expect("bridge ran");
    res.assert_all_commands_valid();
    let window = |a: f64, b: f64| -> Vec<&Value> {
        res.records
            .iter()
            .filter(|r| (a..b).contains(&since(r, &res)))
            .collect()
    };
    let before = window(0.3, 0.95);
    let latched = window(1.3, 1.95);
    let released = window(2.5, 3.3);
    assert!(before.iter().filter(|r| is_forwarded_stand(r)).count() * 10 >= before.len() * 8);
    assert!(
        // A floor, not a rate: the peer drops samples when the host is busy (see above).
        latched.len() > 20 && latched.iter().all(|r| is_bridge_damping(r)),
        "latched e-stop must damp every command ({} received)",
        latched.len()
    );
    assert!(
        released.iter().filter(|r| is_forwarded_stand(r)).count() * 10 >= released.len() * 8,
        "released: {log:?}"
    );
    assert_eq!(stats.safety.estops, 1);
    assert!(log.iter().any(|l| l.contains("emergency stop")), "{log:?}");
}

#[test]
fn a_robot_reporting_another_mode_machine_is_refused_and_never_commanded() {
    let d = domain(6);
    let run = start_bridge(test_config(d), Duration::from_secs(20));
    let res = Peer::start(d, &["--duration", "3.5", "--mode-machine", "3"])
        .finish(Duration::from_secs(30));
    let (r, _, states) = run.finish();
    match r {
        Err(BridgeError::WrongRobot {
            got: 3,
            expected: 5,
        }) => {}
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(
        res.u64("commands"),
        0,
        "a refused robot must never receive a command"
    );
    assert!(
        states.is_empty(),
        "a refused robot's state must not reach the bus"
    );
}
