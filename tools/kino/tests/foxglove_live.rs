//! `--foxglove` through the CLI: `kino demo --foxglove ADDR` adds the bridge to the demo's plan and a client of
//! the Foxglove protocol watches the robot, its goal and the target; `kino replay FILE --foxglove ADDR` serves a
//! recording made by `kino up` to a client that connects before the replay starts.

use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransforms, SceneUpdate};
use foxglove::Decode;
use kino_foxglove::client::FoxgloveClient;
use rt_tests::Children;

fn kino() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_kino"))
}

fn scratch(tag: &str) -> (String, PathBuf) {
    let root = rt_tests::unique_root(tag);
    let dir = std::env::temp_dir().join(&root);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    (root, dir)
}

/// A loopback port free a moment ago.
fn free_addr() -> SocketAddr {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
}

/// Connects once the server listens (the plan starts the bridge among its processes).
fn connect(addr: SocketAddr, within: Duration) -> FoxgloveClient {
    let t0 = Instant::now();
    loop {
        match FoxgloveClient::connect(addr, Duration::from_secs(5)) {
            Ok(c) => return c,
            Err(e) if t0.elapsed() > within => panic!("no Foxglove server on {addr}: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    }
}

#[test]
fn kino_demo_with_foxglove_serves_the_robot_its_goal_and_the_target_while_the_task_runs() {
    let (_root, dir) = scratch("fox-demo");
    let addr = free_addr();
    let demo = Command::new(kino())
        .args([
            "demo",
            "--json",
            "--no-record",
            "--sim",
            "kinematic",
            "--timeout-s",
            "60",
            "--foxglove",
        ])
        .arg(addr.to_string())
        .arg("--run-dir")
        .arg(&dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _demo = Children(vec![demo]);
    let mut c = connect(addr, Duration::from_secs(30));
    let topics = ["/tf", "/goal/tf", "/joint_states", "/markers"];
    c.wait_for_channels(&topics, Duration::from_secs(10))
        .unwrap();
    c.subscribe(&topics).unwrap();
    let (mut tf, mut ghost, mut joints) = (false, false, false);
    let mut entities = std::collections::BTreeSet::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60)
        && !(tf && ghost && joints && entities.contains("goal") && entities.contains("target"))
    {
        let Some(m) = c.next_message(Duration::from_secs(1)).unwrap() else {
            continue;
        };
        match m.topic.as_str() {
            "/tf" => {
                let t = FrameTransforms::decode(&m.payload[..]).unwrap();
                tf |= t
                    .transforms
                    .iter()
                    .any(|t| t.child_frame_id == "torso_link");
            }
            "/goal/tf" => ghost = true,
            "/joint_states" => joints = true,
            "/markers" => {
                let up = SceneUpdate::decode(&m.payload[..]).unwrap();
                entities.extend(up.entities.into_iter().map(|e| e.id));
            }
            _ => {}
        }
    }
    assert!(
        tf && ghost && joints,
        "tf {tf}, goal tf {ghost}, joints {joints}"
    );
    assert!(
        entities.contains("goal") && entities.contains("target"),
        "{entities:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kino_replay_with_foxglove_serves_a_recording_to_a_client_that_connected_first() {
    let (root, dir) = scratch("fox-replay");
    let launch = rt_tests::write_launch(&dir, &root, "");
    let run_dir = dir.join("run");
    let up = Command::new(kino())
        .arg("up")
        .arg(&launch)
        .args(["--seconds", "3", "--run-dir"])
        .arg(&run_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(up.success());
    let recording = run_dir.join("recording.mcap");
    assert!(recording.is_file());

    let addr = free_addr();
    let replay = Command::new(kino())
        .arg("replay")
        .arg(&recording)
        .args(["--root", &format!("{root}-replay"), "--foxglove"])
        .arg(addr.to_string())
        .args(["--foxglove-wait-s", "30"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut replay = Children(vec![replay]);
    let mut c = connect(addr, Duration::from_secs(20));
    c.wait_for_channels(&["/tf"], Duration::from_secs(10))
        .unwrap();
    c.subscribe(&["/tf"]).unwrap();
    let mut zs = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) && zs.len() < 10 {
        if let Some(m) = c.next_message(Duration::from_secs(1)).unwrap() {
            let t = FrameTransforms::decode(&m.payload[..]).unwrap();
            zs.push(t.transforms[0].translation.unwrap().z);
        }
    }
    assert!(zs.len() >= 10, "replayed transforms: {zs:?}");
    assert!(zs.iter().all(|z| *z > 0.5 && *z < 1.0), "{zs:?}");
    // The replay ends with the recording and stops its bridge.
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = replay.0[0].try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the replay did not end"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kino_up_with_foxglove_adds_the_bridge_to_a_launch_file_and_serves_the_robot() {
    let (root, dir) = scratch("fox-up");
    let launch = rt_tests::write_launch(&dir, &root, "");
    let addr = free_addr();
    let up = Command::new(kino())
        .arg("up")
        .arg(&launch)
        .args(["--seconds", "20", "--no-record", "--foxglove"])
        .arg(addr.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _up = Children(vec![up]);
    let mut c = connect(addr, Duration::from_secs(20));
    c.wait_for_channels(&["/tf", "/joint_states"], Duration::from_secs(10))
        .unwrap();
    c.subscribe(&["/tf", "/joint_states"]).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(15) && seen.len() < 2 {
        if let Some(m) = c.next_message(Duration::from_secs(1)).unwrap() {
            seen.insert(m.topic);
        }
    }
    assert_eq!(seen.len(), 2, "{seen:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
