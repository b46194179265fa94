//! The perception process on the bus: the MuJoCo backend renders the G1's head camera and publishes the object's
//! truth only on the evaluation topic; the `perception` process detects the box's AprilTags, places the camera by
//! the robot state's kinematics and publishes the object state the runtime uses, flagged as perceived. Its pose is
//! checked against the simulator's truth; when the images stop, the pose ages and is then dropped. The recording of
//! that run, replayed with its head camera images (`kino replay --head-images`), gives a fresh perception process
//! the same pose: the robot-side input path for recorded images.
use std::process::Command;
use std::time::{Duration, Instant};

use glam::DVec3;
use ipc_schemas::geom::{angle_diff, quat_yaw_of};
use ipc_schemas::{object_source, ObjectState, Topic};
use rt_tests::bin;

const BOX: [f64; 4] = [1.3, 0.1, 0.204, 0.35];

#[test]
fn the_perception_process_publishes_the_boxs_pose_from_the_head_camera_drops_it_when_the_images_stop_and_sees_it_again_in_the_recording(
) {
    let root = rt_tests::unique_root("percept");
    let rec_dir = std::env::temp_dir().join(&root);
    let bus = kino_bus::Bus::new(&root, "perception-test", ipc_schemas::source::TEST).unwrap();
    let mut perceived = bus.subscriber::<ObjectState>().unwrap();
    let mut truth = bus
        .pubsub_service_for::<ObjectState>(Topic::ObjectTruth)
        .unwrap()
        .subscriber()
        .unwrap();
    let object = BOX.map(|v| v.to_string()).join(",");
    // The task's physics: the 29-DoF G1 standing on the holosoma policy (zero command), the box ahead of it.
    let ws = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let holosoma = std::path::PathBuf::from(
        std::env::var("KINO_HOLOSOMA_DIR").expect("KINO_HOLOSOMA_DIR (source .cache/env.sh)"),
    );
    let mut procs = rt_tests::spawn_task_physics_with(
        &root,
        &object,
        &[
            "--camera-hz",
            "5",
            "--camera-size",
            "640x480",
            "--head-camera",
            "--perceived-object",
            // Robot time no faster than the wall clock, as in the perception scenario: an unpaced lockstep run
            // keeps both vCPUs busy, and the nice-19 recorder beside it then recorded 0.3 s of a 7 s run (one
            // head image) on a loaded host, so the replay below had nothing to find the box in.
            "--paced",
        ],
        &[
            "--policy".into(),
            holosoma
                .join("models/loco/g1_29dof/fastsac_g1_29dof.onnx")
                .into_os_string(),
            "--policy-contract".into(),
            format!("{ws}/weights/holosoma_g1_29dof_loco.json").into(),
        ],
    );
    procs.0.push(
        Command::new(bin("perception"))
            .args(["--root", &root, "--hold-s", "1.5"])
            .spawn()
            .expect("starting perception"),
    );
    let mut recorder = rt_tests::Children(vec![Command::new(bin("recorder"))
        .args([
            "--root",
            &root,
            "--name",
            "run.mcap",
            "--camera-hz",
            "5",
            "--out",
        ])
        .arg(&rec_dir)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starting the recorder")]);

    // The first valid perceived pose, with the truth beside it.
    let mut truth_pose = None;
    let seen = rt_tests::wait_until(Duration::from_secs(90), || {
        while let Ok(Some(t)) = truth.next() {
            truth_pose = Some(t);
        }
        while let Ok(Some(o)) = perceived.next() {
            assert_eq!(
                o.source,
                object_source::PERCEPTION,
                "only perception publishes the object state: {o:?}"
            );
            if o.valid != 0 && truth_pose.is_some() {
                return Some(o);
            }
        }
        None
    });
    let o = seen.expect("a perceived box within 90 s");
    let t = truth_pose.expect("the simulator's truth on object_truth");
    assert_eq!(t.source, object_source::SIMULATOR);
    let err = (DVec3::from(o.pos.map(f64::from)) - DVec3::from(t.pos.map(f64::from))).length();
    let yerr = angle_diff(quat_yaw_of(&o.quat), quat_yaw_of(&t.quat))
        .abs()
        .to_degrees();
    eprintln!(
        "perceived {:?} vs truth {:?}: {:.1} mm, yaw {:.2}°, age {} ms",
        o.pos,
        t.pos,
        err * 1000.0,
        yerr,
        o.age_ms
    );
    assert!(err < 0.03, "position error {:.1} mm", err * 1000.0);
    assert!(yerr < 3.0, "yaw error {yerr:.2}°");
    assert_eq!(o.half_extents, [0.2355, 0.2295, 0.204]);

    // A few more seconds of images for the recording (replayed below), then the subscriber is caught up.
    std::thread::sleep(Duration::from_secs(4));
    while let Ok(Some(_)) = perceived.next() {}

    // No more images: the pose is held with a growing age, then dropped (valid 0) — never a stale pose as new.
    // The backend is the first process: stopping it stops the images.
    kino_launch::child::terminate(&procs.0[0]);
    let _ = procs.0[0].wait();
    let t0 = Instant::now();
    let mut oldest_valid = 0u32;
    let dropped = rt_tests::wait_until(Duration::from_secs(10), || {
        while let Ok(Some(o)) = perceived.next() {
            if o.valid != 0 {
                assert!(o.age_ms >= oldest_valid, "age never goes back: {o:?}");
                oldest_valid = o.age_ms;
            } else {
                return Some(t0.elapsed());
            }
        }
        None
    });
    let perception = procs.0.last_mut().unwrap();
    kino_launch::child::terminate(perception);
    let status = perception.wait().unwrap();
    let dropped = dropped.expect("the pose is dropped once the images stop");
    eprintln!(
        "held up to {oldest_valid} ms, dropped {:.2} s after the images stopped",
        dropped.as_secs_f64()
    );
    assert!(oldest_valid >= 1000, "held while unseen: {oldest_valid} ms");
    assert!(dropped < Duration::from_secs(4), "dropped in {dropped:?}");
    assert!(status.success(), "perception exits cleanly: {status}");

    // The recording's robot states and head camera images, replayed on a fresh bus: a fresh perception process
    // finds the box where the simulator has it.
    kino_launch::child::terminate(&recorder.0[0]);
    let status = recorder.0[0].wait().unwrap();
    assert!(status.success(), "the recorder exits cleanly: {status}");
    let replay_root = rt_tests::unique_root("percept-replay");
    let bus2 =
        kino_bus::Bus::new(&replay_root, "perception-test", ipc_schemas::source::TEST).unwrap();
    let mut replayed = bus2.subscriber::<ObjectState>().unwrap();
    let mut replay = rt_tests::Children(vec![
        Command::new(bin("perception"))
            .args(["--root", &replay_root, "--hold-s", "1.5"])
            .spawn()
            .expect("starting perception on the replay"),
        Command::new(bin("kino"))
            .arg("replay")
            .arg(rec_dir.join("run.mcap"))
            // The robot states and the images only: the recorded (perceived) object state stays out.
            .args([
                "--root",
                &replay_root,
                "--speed",
                "2",
                "--topics",
                "robot_state",
            ])
            .args(["--head-images", "--wait-s", "10"])
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("starting kino replay"),
    ]);
    let o = rt_tests::wait_until(Duration::from_secs(60), || {
        while let Ok(Some(o)) = replayed.next() {
            if o.valid != 0 {
                return Some(o);
            }
        }
        None
    })
    .expect("a perceived box from the replayed images within 60 s");
    let err = (DVec3::from(o.pos.map(f64::from)) - DVec3::from(t.pos.map(f64::from))).length();
    let yerr = angle_diff(quat_yaw_of(&o.quat), quat_yaw_of(&t.quat))
        .abs()
        .to_degrees();
    eprintln!(
        "from the recording: {:?} vs truth {:?}: {:.1} mm, yaw {:.2}°",
        o.pos,
        t.pos,
        err * 1000.0,
        yerr
    );
    assert_eq!(o.source, object_source::PERCEPTION);
    assert!(err < 0.03, "position error {:.1} mm", err * 1000.0);
    assert!(yerr < 3.0, "yaw error {yerr:.2}°");
    let status = replay.0[1].wait().unwrap();
    assert!(status.success(), "kino replay exits cleanly: {status}");
    kino_launch::child::terminate(&replay.0[0]);
    assert!(
        replay.0[0].wait().unwrap().success(),
        "perception exits cleanly"
    );
    let _ = std::fs::remove_dir_all(&rec_dir);
}

#[test]
fn poses_from_a_mocap_bridge_over_udp_become_the_object_state_and_bad_datagrams_are_refused() {
    let root = rt_tests::unique_root("mocap");
    let bus = kino_bus::Bus::new(&root, "mocap-test", ipc_schemas::source::TEST).unwrap();
    let mut object = bus.subscriber::<ObjectState>().unwrap();
    // A free port: taken and released (the perception process binds it next).
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let addr = format!("127.0.0.1:{port}");
    let mut perception = Command::new(bin("perception"))
        .args(["--root", &root, "--hold-s", "1.0", "--mocap-udp", &addr])
        .spawn()
        .expect("starting perception");
    let bridge = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let send = |d: &str| {
        bridge.send_to(d.as_bytes(), &addr).unwrap();
    };
    let pose =
        r#"{"object": "box", "pos": [2.0, 0.5, 0.204], "quat": [0.9659258, 0, 0, 0.2588190]}"#;
    // Three agreeing poses start the track, as three detections would.
    let seen = rt_tests::wait_until(Duration::from_secs(20), || {
        send(pose);
        std::thread::sleep(Duration::from_millis(20));
        while let Ok(Some(o)) = object.next() {
            if o.valid != 0 {
                return Some(o);
            }
        }
        None
    })
    .expect("the mocap pose on the object topic");
    assert_eq!(seen.source, object_source::MOCAP, "{seen:?}");
    assert!((DVec3::from(seen.pos.map(f64::from)) - DVec3::new(2.0, 0.5, 0.204)).length() < 1e-5);
    assert!((quat_yaw_of(&seen.quat) - 30f64.to_radians()).abs() < 1e-4);
    assert_eq!(seen.half_extents, [0.2355, 0.2295, 0.204]);
    // Malformed and impossible poses change nothing; the last good pose ages out once the bridge is quiet.
    for bad in [
        "{\"object\": \"box\", \"pos\": [9, 9], \"quat\": [1, 0, 0, 0]}",
        "{\"object\": \"crate\", \"pos\": [9, 9, 9], \"quat\": [1, 0, 0, 0]}",
        "{\"object\": \"box\", \"pos\": [9, 9, 9], \"quat\": [2, 0, 0, 0]}",
        "garbage",
    ] {
        send(bad);
    }
    let t0 = Instant::now();
    let dropped = rt_tests::wait_until(Duration::from_secs(10), || {
        while let Ok(Some(o)) = object.next() {
            if o.valid == 0 {
                return Some(t0.elapsed());
            }
            assert!(
                (DVec3::from(o.pos.map(f64::from)) - DVec3::new(2.0, 0.5, 0.204)).length() < 1e-5,
                "a refused datagram moved the object: {o:?}"
            );
        }
        None
    })
    .expect("dropped after the hold time");
    assert!(dropped < Duration::from_secs(4), "{dropped:?}");
    kino_launch::child::terminate(&perception);
    assert!(perception.wait().unwrap().success());
}
