//! The live view against real processes: the kinematic plant and `control` on a private bus root, the
//! `foxglove_bridge` process serving it, and clients of the Foxglove protocol.
//!
//! The kinematic plant publishes no camera (only the MuJoCo backend renders one), so the image channel is fed by
//! a test publisher of camera frames on the same root; the goal comes from a test publisher as the executive's
//! would.

use foxglove::messages::{FrameTransforms, JointStates, Log, RawImage, SceneUpdate};
use foxglove::{Decode, Encode};
use ipc_schemas::{camera_id, source, Goal, NUM_JOINTS};
use kino_bus::Bus;
use kino_foxglove::client::{Advertised, FoxgloveClient};
use rt_tests::{bin, unique_root, Children};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn scratch(tag: &str, root: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kino-fox-{tag}-{root}"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The kinematic plant and a non-real-time control loop on `root`, until the test ends.
fn plant_and_control(root: &str) -> Children {
    let sim = Command::new(bin("sim"))
        .args(["--root", root])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting sim");
    std::thread::sleep(Duration::from_millis(200));
    let control = Command::new(bin("control"))
        .args(["--root", root, "--priority", "0", "--no-mlock"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting control");
    Children(vec![sim, control])
}

/// The bridge on `root` on a free loopback port; returns the process and its address.
fn bridge(root: &str, extra: &[&str], nice: i32) -> (std::process::Child, SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_foxglove_bridge"))
        .args([
            "--root",
            root,
            "--bind",
            "127.0.0.1:0",
            "--nice",
            &nice.to_string(),
        ])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting foxglove_bridge");
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .trim()
        .strip_prefix("serving ws://")
        .unwrap_or_else(|| panic!("the bridge did not start: {line:?}"))
        .parse()
        .unwrap();
    (child, addr)
}

type Feed = std::thread::JoinHandle<Result<u64, kino_bus::BusError>>;

/// Third-person camera frames of `w`×`h` at `hz` on `root` until stopped.
fn camera_publisher(root: &str, w: u32, h: u32, hz: f64, stop: Arc<AtomicBool>) -> Feed {
    kino_foxglove::feed::camera_feed(root, camera_id::THIRD_PERSON, w, h, hz, stop).unwrap()
}

/// The schema a channel advertised is exactly the SDK's for `T`, and the payload decodes under it.
fn decode<T: Encode + Decode>(ch: &Advertised, payload: &[u8]) -> T {
    let s = T::get_schema().unwrap();
    assert_eq!(ch.schema_name, s.name, "{}", ch.topic);
    assert_eq!(
        (ch.encoding.as_str(), ch.schema_encoding.as_str()),
        ("protobuf", "protobuf")
    );
    assert_eq!(
        ch.schema,
        &s.data[..],
        "{}: the advertised descriptor set is the SDK's",
        ch.topic
    );
    T::decode(payload).unwrap_or_else(|e| panic!("{}: {e}", ch.topic))
}

/// The two multi-process tests of this file run one at a time: each starts a plant, a loop, bridges and a 30 Hz
/// camera, and the overrun comparison below is only meaningful when its two loops are not also competing with the
/// other test's processes on this 2-core machine (it failed in a full suite run with both at once, and passed alone).
static MACHINE: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn a_client_receives_transforms_joints_goal_and_images_that_decode_under_the_advertised_schemas() {
    let _machine = MACHINE.lock().unwrap_or_else(|p| p.into_inner());
    let root = unique_root("fox-live");
    let _plant = plant_and_control(&root);
    let (b, addr) = bridge(&root, &["--camera-hz", "20", "--target", "2.5,1.0"], 0);
    let _bridge = Children(vec![b]);
    let stop = Arc::new(AtomicBool::new(false));
    let cam = camera_publisher(&root, 64, 48, 20.0, stop.clone());
    // The head camera shares the topic; its frames go to their own channel.
    let head = kino_foxglove::feed::camera_feed(&root, camera_id::HEAD, 32, 24, 20.0, stop.clone())
        .unwrap();
    // The goal, as the executive sends it: the default pose a metre ahead.
    let bus = Bus::new(&root, "test-goal", source::TEST).unwrap();
    let mut goals = bus.publisher::<Goal>().unwrap();
    let mut g = Goal {
        goal_id: 42,
        root_pos: [1.0, 0.0, 0.75],
        root_quat: [1.0, 0.0, 0.0, 0.0],
        library_index: 3,
        duration_s: 2.0,
        ..Default::default()
    };
    for (i, q) in kino_robot::default_pose().iter().enumerate() {
        g.q[i] = *q as f32;
    }
    goals.publish(&g).unwrap();

    let mut c = FoxgloveClient::connect(addr, Duration::from_secs(5)).unwrap();
    let topics = [
        "/tf",
        "/goal/tf",
        "/joint_states",
        "/joint_command",
        "/markers",
        "/camera/image",
        "/camera/head/image",
        "/control/status",
        "/log",
        "/robot_description",
    ];
    c.wait_for_channels(&topics, Duration::from_secs(10))
        .unwrap();
    assert!(c.server_info.is_some());
    c.subscribe(&topics).unwrap();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut entities = std::collections::BTreeSet::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20)
        && (topics.iter().any(|t| !seen.contains_key(*t)) || !entities.contains("goal"))
    {
        let Some(m) = c.next_message(Duration::from_secs(1)).unwrap() else {
            continue;
        };
        let ch = c.channel(&m.topic).unwrap().clone();
        *seen.entry(m.topic.clone()).or_default() += 1;
        match m.topic.as_str() {
            "/tf" => {
                let tf: FrameTransforms = decode(&ch, &m.payload);
                let root_tf = &tf.transforms[0];
                assert_eq!(
                    (
                        root_tf.parent_frame_id.as_str(),
                        root_tf.child_frame_id.as_str()
                    ),
                    ("world", "pelvis")
                );
                let z = root_tf.translation.unwrap().z;
                assert!(z > 0.5 && z < 1.0, "the pelvis stands: z = {z}");
                assert!(tf
                    .transforms
                    .iter()
                    .any(|t| t.child_frame_id == "left_ankle_roll_link"));
                // Log times are Unix time (Foxglove's clock), not the bus's monotonic clock.
                assert!(m.log_time > 1_600_000_000_000_000_000, "{}", m.log_time);
            }
            "/goal/tf" => {
                let tf: FrameTransforms = decode(&ch, &m.payload);
                assert_eq!(tf.transforms[0].child_frame_id, "goal/pelvis");
                assert!((tf.transforms[0].translation.unwrap().x - 1.0).abs() < 1e-6);
            }
            "/joint_states" | "/joint_command" => {
                let js: JointStates = decode(&ch, &m.payload);
                assert_eq!(js.joints.len(), NUM_JOINTS);
                let names: Vec<&str> = js.joints.iter().map(|j| j.name.as_str()).collect();
                assert_eq!(names, kino_robot::joint_names());
            }
            "/markers" => {
                let up: SceneUpdate = decode(&ch, &m.payload);
                for e in &up.entities {
                    if e.id == "goal" {
                        assert_eq!(e.texts[0].text, "goal 42 (keyframe 3)");
                    }
                    entities.insert(e.id.clone());
                }
            }
            "/camera/image" => {
                let img: RawImage = decode(&ch, &m.payload);
                assert_eq!(
                    (img.width, img.height, img.encoding.as_str()),
                    (64, 48, "rgb8")
                );
                assert_eq!(img.data.len(), 64 * 48 * 3);
                assert_eq!(&img.data[1..6], &[1, 2, 3, 4, 5]);
                assert_eq!(img.frame_id, "camera");
            }
            "/camera/head/image" => {
                let img: RawImage = decode(&ch, &m.payload);
                assert_eq!((img.width, img.height), (32, 24), "only head frames here");
                assert_eq!(
                    img.frame_id, "d435_link",
                    "in the description's camera frame"
                );
            }
            "/log" => {
                let l: Log = decode(&ch, &m.payload);
                assert!(!l.message.is_empty());
            }
            "/control/status" => {
                assert_eq!(ch.encoding, "json");
                let v: serde_json::Value = serde_json::from_slice(&m.payload).unwrap();
                assert_eq!(v["loop_allocations"], 0);
                assert!(v["mode"].is_string());
            }
            "/robot_description" => {
                let v: serde_json::Value = serde_json::from_slice(&m.payload).unwrap();
                let urdf = v["data"].as_str().unwrap();
                assert!(urdf.contains("<robot name=") && urdf.contains("<link name=\"pelvis\">"));
            }
            _ => {}
        }
    }
    stop.store(true, Ordering::Relaxed);
    assert!(cam.join().unwrap().unwrap() > 0);
    assert!(head.join().unwrap().unwrap() > 0);
    for t in topics {
        assert!(seen.contains_key(t), "nothing on {t}; seen {seen:?}");
    }
    for e in ["goal", "object", "target", "path"] {
        assert!(entities.contains(e), "no {e} marker; {entities:?}");
    }
}

fn loop_figures(report: &Path) -> (u64, u64, u64) {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    let l = &v["loop"];
    (
        l["ticks"].as_u64().unwrap(),
        l["overruns"].as_u64().unwrap(),
        l["allocations_in_loop"].as_u64().unwrap(),
    )
}

fn wait_exit(children: &mut Children, i: usize, timeout: Duration) {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if let Ok(Some(_)) = children.0[i].try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("process {i} did not finish within {timeout:?}");
}

/// One setup beside a loop: the kinematic plant, the bridge (nice 19, off the loop's CPU) and full-size camera
/// frames on a root of its own, with or without a client that subscribes and never reads.
struct Setup {
    root: String,
    dir: PathBuf,
    stats: PathBuf,
    stop: Arc<AtomicBool>,
    camera: Option<Feed>,
    client: Option<FoxgloveClient>,
    processes: Children,
}

fn cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl Setup {
    fn new(stalled_client: bool) -> Setup {
        let root = unique_root(if stalled_client {
            "fox-stall"
        } else {
            "fox-noclient"
        });
        let dir = scratch("stall", &root);
        let stats = dir.join("bridge.json");
        let others: Vec<String> = (0..cpus().saturating_sub(1))
            .map(|c| c.to_string())
            .collect();
        let cpus = others.join(",");
        let mut args = vec!["--camera-hz", "30", "--stats-json", stats.to_str().unwrap()];
        if !others.is_empty() {
            args.extend(["--cpus", &cpus]);
        }
        let (b, addr) = bridge(&root, &args, 19);
        let stop = Arc::new(AtomicBool::new(false));
        let camera = Some(camera_publisher(&root, 640, 480, 30.0, stop.clone()));
        let client = stalled_client.then(|| {
            let mut c = FoxgloveClient::connect(addr, Duration::from_secs(5)).unwrap();
            let topics = ["/tf", "/joint_states", "/camera/image", "/markers", "/log"];
            c.wait_for_channels(&topics, Duration::from_secs(10))
                .unwrap();
            c.subscribe(&topics).unwrap();
            // From here on the client reads nothing.
            c
        });
        let sim = Command::new(bin("sim"))
            .args(["--root", &root])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting sim");
        Setup {
            root,
            dir,
            stats,
            stop,
            camera,
            client,
            processes: Children(vec![b, sim]),
        }
    }

    /// The loop as deployed (SCHED_FIFO, pinned to the last CPU) for `seconds`.
    fn start_control(&mut self, seconds: f64) {
        let control = Command::new(bin("control"))
            .args(["--root", &self.root, "--cpu", &(cpus() - 1).to_string()])
            .args(["--seconds", &seconds.to_string()])
            .arg("--report-json")
            .arg(self.dir.join("control.json"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting control");
        self.processes.0.push(control);
    }

    /// Waits for the loop to end; its (ticks, overruns, allocations) and the bridge's counters.
    fn finish(mut self) -> ((u64, u64, u64), kino_foxglove::BridgeStats) {
        wait_exit(&mut self.processes, 2, Duration::from_secs(60));
        self.stop.store(true, Ordering::Relaxed);
        if let Some(c) = self.camera.take() {
            c.join().unwrap().unwrap();
        }
        // The counters file is rewritten every second.
        std::thread::sleep(Duration::from_millis(1200));
        let s = serde_json::from_slice(&std::fs::read(&self.stats).unwrap()).unwrap();
        let figures = loop_figures(&self.dir.join("control.json"));
        drop(self.client.take());
        let _ = std::fs::remove_dir_all(&self.dir);
        (figures, s)
    }
}

#[test]
fn a_client_that_never_reads_costs_the_loop_nothing_and_its_outbox_drops_are_counted() {
    let _machine = MACHINE.lock().unwrap_or_else(|p| p.into_inner());
    const SECONDS: f64 = 4.0;
    // Two loops at the same time on the same CPU, one beside a bridge with no client, one beside a bridge with a
    // stalled client: a host stall (this VM has many) hits both alike. A loop's overruns here are the host's (1–5
    // per 2000 ticks on this VM with or without a client, measured 2026-12-17); the test passes on the first pair
    // where the loop beside the stalled client has no more than the other, and fails only if all five fall on the
    // wrong side of that noise — an effect of the client would put every pair there.
    let mut pairs = Vec::new();
    for _ in 0..5 {
        let mut a = Setup::new(false);
        let mut b = Setup::new(true);
        a.start_control(SECONDS);
        b.start_control(SECONDS);
        let ((ticks_a, over_a, alloc_a), without) = a.finish();
        let ((ticks_b, over_b, alloc_b), s) = b.finish();
        eprintln!(
            "loop without a client: {ticks_a} ticks, {over_a} overruns; with a stalled client: {ticks_b} ticks, \
             {over_b} overruns; the stalled client's outbox dropped {} frames ({} bytes), wrote {}",
            s.outbox.frames_dropped, s.outbox.bytes_dropped, s.outbox.frames_out
        );
        assert!(ticks_a > 1000 && ticks_b > 1000, "{ticks_a} {ticks_b}");
        assert_eq!((alloc_a, alloc_b), (0, 0), "allocations in the loop");
        assert_eq!(without.outbox.connections, 0);
        assert_eq!(
            s.outbox.clients, 1,
            "the stalled client is still connected: {s:?}"
        );
        assert!(
            s.outbox.frames_dropped > 0,
            "the stalled client's outbox dropped nothing: {s:?}"
        );
        assert!(s.published["/camera/image"] > 0, "{s:?}");
        assert_eq!(s.bus_queue_drops, 0, "{s:?}");
        pairs.push((over_a, over_b));
        if over_b <= over_a {
            return;
        }
    }
    panic!("overruns (without, with a stalled client) in every pair: {pairs:?}");
}

#[test]
fn the_shipped_urdf_is_the_one_the_bridge_serves_and_the_layout_names_only_served_topics() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("layout");
    let shipped = std::fs::read_to_string(dir.join("g1_29dof.urdf")).unwrap();
    assert_eq!(
        shipped,
        kino_viz::urdf(&kino_robot::Model::g1()),
        "regenerate: foxglove_bridge --write-urdf services/foxglove_bridge/layout/g1_29dof.urdf"
    );
    let layout: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("kino.json")).unwrap()).unwrap();
    // Every topic a panel or layer reads is a channel the bridge serves.
    let mut named = Vec::new();
    fn walk(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    match (k.as_str(), x.as_str()) {
                        ("topic" | "imageTopic" | "topicToRender" | "topicPath", Some(t)) => {
                            out.push(t.into())
                        }
                        ("value", Some(t)) if t.starts_with('/') => {
                            out.push(t.split('.').next().unwrap_or(t).into())
                        }
                        _ => walk(x, out),
                    }
                    if k == "topics" {
                        out.extend(x.as_object().into_iter().flat_map(|t| t.keys().cloned()));
                    }
                }
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    walk(&layout["configById"], &mut named);
    assert!(named.len() >= 8, "{named:?}");
    for t in &named {
        assert!(
            kino_foxglove::bridge::CHANNELS.contains(&t.as_str()),
            "{t} is not served"
        );
    }
    let layers = &layout["configById"]["3D!kino"]["layers"];
    assert_eq!(layers["g1-goal"]["framePrefix"], kino_viz::GOAL_PREFIX);
    assert_eq!(layers["g1"]["topic"], "/robot_description");
}
