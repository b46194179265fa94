//! Shared helpers of the recorder tests: unique bus roots and directories, a synthetic run, the Python reader.
#![allow(dead_code)]

use ipc_schemas::*;
use kino_bus::Bus;
use kino_recorder::replay::RawPort;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static N: AtomicU32 = AtomicU32::new(0);

/// A bus root no other test (or test run) uses.
pub fn root(tag: &str) -> String {
    format!(
        "rec-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    )
}

/// A fresh directory under the system temp dir.
pub fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "rec-test-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// What a synthetic run published, per topic, in order.
#[derive(Default, Debug)]
pub struct Published {
    pub states: Vec<RobotState>,
    pub commands: Vec<JointCommand>,
    pub goals: Vec<Goal>,
    pub objects: Vec<ObjectState>,
    pub statuses: Vec<ControlStatus>,
    pub logs: Vec<PlannerLog>,
    pub vlm_requests: Vec<VlmRequest>,
    pub vlm_replies: Vec<VlmReply>,
    pub overrides: Vec<SafetyOverride>,
    pub cameras: u64,
}

impl Published {
    pub fn counts(&self) -> BTreeMap<&'static str, u64> {
        BTreeMap::from([
            ("robot_state", self.states.len() as u64),
            ("joint_command", self.commands.len() as u64),
            ("goal", self.goals.len() as u64),
            ("object_state", self.objects.len() as u64),
            ("control_status", self.statuses.len() as u64),
            ("planner_log", self.logs.len() as u64),
            ("vlm_request", self.vlm_requests.len() as u64),
            ("vlm_reply", self.vlm_replies.len() as u64),
            ("safety_override", self.overrides.len() as u64),
        ])
    }
}

fn stamped<T: Message>(m: &T, seq: u64) -> T {
    // What the typed publisher does, so the test knows the exact message that went out.
    let mut m = *m;
    *m.header_mut() = Header::now(seq, source::TEST);
    m
}

/// Publishes a synthetic run on `root` for `duration`: state and command at `hz`, goal and object at hz/10,
/// status at hz/5, planner records, a VLM request (with a camera frame) and reply, a safety override.
/// A `pause` stops every publisher once for that long in the middle (to make a gap).
pub fn publish_run(root: &str, hz: f64, duration: Duration, pause: Option<Duration>) -> Published {
    let bus = Bus::new(
        root,
        &format!("test-pub-{}", N.fetch_add(1, Ordering::SeqCst)),
        source::TEST,
    )
    .unwrap();
    // Raw ports so the exact bytes (header included) are known: the typed publisher stamps inside.
    let mut p_state = RawPort::<RobotState>::open(&bus).unwrap();
    let mut p_cmd = RawPort::<JointCommand>::open(&bus).unwrap();
    let mut p_goal = RawPort::<Goal>::open(&bus).unwrap();
    let mut p_obj = RawPort::<ObjectState>::open(&bus).unwrap();
    let mut p_status = RawPort::<ControlStatus>::open(&bus).unwrap();
    let mut p_log = RawPort::<PlannerLog>::open(&bus).unwrap();
    let mut p_req = RawPort::<VlmRequest>::open(&bus).unwrap();
    let mut p_rep = RawPort::<VlmReply>::open(&bus).unwrap();
    let mut p_ovr = RawPort::<SafetyOverride>::open(&bus).unwrap();
    let cam_svc = bus.pubsub_service::<CameraFrame>().unwrap();
    let p_cam = cam_svc.raw_publisher().unwrap();

    let mut out = Published::default();
    let period = Duration::from_secs_f64(1.0 / hz);
    let n = (duration.as_secs_f64() * hz) as u64;
    let start = Instant::now();
    let mut paused = false;
    for k in 1..=n {
        let due = start
            + period * k as u32
            + if paused {
                pause.unwrap_or_default()
            } else {
                Duration::ZERO
            };
        while Instant::now() < due {
            std::thread::sleep(Duration::from_micros(200));
        }
        if let Some(p) = pause.filter(|_| !paused && k == n / 2) {
            paused = true;
            std::thread::sleep(p);
        }
        let x = k as f32;
        let mut s = RobotState::default();
        for j in 0..NUM_JOINTS {
            s.q[j] = (x * 0.01 + j as f32 * 0.1).sin() * 0.4;
            s.dq[j] = x * 1e-3 - j as f32;
            s.tau[j] = 1.0 / (j as f32 + x);
        }
        s.root_pos = [x * 1e-3, 0.1, 0.78];
        s.root_quat = [(x * 0.01).cos(), 0.0, 0.0, (x * 0.01).sin()];
        s.tick = k;
        let s = stamped(&s, k);
        p_state.send(s).unwrap();
        out.states.push(s);

        let mut c = JointCommand {
            state_seq: k,
            goal_id: 1 + k / 50,
            mode: ControlMode::Policy as u32,
            ..Default::default()
        };
        c.q = s.q;
        c.kp = [80.0; NUM_JOINTS];
        let c = stamped(&c, k);
        p_cmd.send(c).unwrap();
        out.commands.push(c);

        if k % 10 == 1 {
            let i = out.goals.len() as u64 + 1;
            let g = Goal {
                goal_id: i,
                root_pos: [1.0 + i as f32, 0.5, 0.78],
                root_quat: QUAT_IDENTITY,
                has_object: 1,
                object_pos: [1.5, 0.5, 0.8],
                object_quat: QUAT_IDENTITY,
                duration_s: 2.5,
                ..Default::default()
            };
            let g = stamped(&g, i);
            p_goal.send(g).unwrap();
            out.goals.push(g);
            let o = ObjectState {
                pos: [1.5, 0.5 + i as f32 * 0.01, 0.8],
                quat: QUAT_IDENTITY,
                half_extents: [0.15, 0.1, 0.12],
                object_id: 3,
                valid: 1,
                ..Default::default()
            };
            let o = stamped(&o, i);
            p_obj.send(o).unwrap();
            out.objects.push(o);
        }
        if k % 5 == 2 {
            let i = out.statuses.len() as u64 + 1;
            let st = ControlStatus {
                ticks: k * 4,
                wake_p50_us: 40.0 + x * 0.01,
                mode: 4,
                ..Default::default()
            };
            let st = stamped(&st, i);
            p_status.send(st).unwrap();
            out.statuses.push(st);
        }
        if k % 40 == 3 {
            let i = out.logs.len() as u64 + 1;
            let json = format!("{{\"event\":\"decision\",\"n\":{i},\"keyframe\":\"reach_box\"}}");
            let l = stamped(
                &PlannerLog {
                    json: Text::new(&json).unwrap(),
                    ..Default::default()
                },
                i,
            );
            p_log.send(l).unwrap();
            out.logs.push(l);
        }
        if k == n / 3 {
            // A frame of each camera, then the VLM request that refers to the third-person one and the reply.
            for (seq, camera) in [(2, camera_id::HEAD), (1, camera_id::THIRD_PERSON)] {
                let mut cam = p_cam.loan_uninit().unwrap();
                let p = cam.payload_mut().as_mut_ptr();
                // SAFETY: every field of the shared-memory sample is written through raw pointers before
                // assume_init (the 900 kB frame never passes through the stack).
                let cam = unsafe {
                    std::ptr::addr_of_mut!((*p).header).write(Header::now(seq, source::TEST));
                    std::ptr::addr_of_mut!((*p).width).write(32);
                    std::ptr::addr_of_mut!((*p).height).write(24);
                    std::ptr::addr_of_mut!((*p).camera).write(camera);
                    std::ptr::addr_of_mut!((*p)._reserved).write(0);
                    let d = std::ptr::addr_of_mut!((*p).data) as *mut u8;
                    for i in 0..CAMERA_MAX_BYTES {
                        d.add(i).write((i % 251) as u8);
                    }
                    cam.assume_init()
                };
                cam.send().unwrap();
                out.cameras += 1;
            }
            std::thread::sleep(Duration::from_millis(5));
            let mut r = VlmRequest {
                request_id: 11,
                camera_seq: 1,
                ..Default::default()
            };
            r.instruction.set("put the box on the table").unwrap();
            r.context_json.set("{\"stance\":\"standing\"}").unwrap();
            let r = stamped(&r, 1);
            p_req.send(r).unwrap();
            out.vlm_requests.push(r);
            let mut rep = VlmReply {
                request_id: 11,
                latency_us: 812_000,
                model_us: 640_000,
                keyframe_index: 2,
                ..Default::default()
            };
            rep.keyframe.set("reach_box").unwrap();
            let rep = stamped(&rep, 1);
            p_rep.send(rep).unwrap();
            out.vlm_replies.push(rep);
            let mut o = SafetyOverride {
                mode: ControlMode::Damping as u32,
                ..Default::default()
            };
            o.reason.set("test override").unwrap();
            let o = stamped(&o, 1);
            p_ovr.send(o).unwrap();
            out.overrides.push(o);
        }
    }
    // Give the recorder a moment to take the last samples.
    std::thread::sleep(Duration::from_millis(50));
    out
}

/// The Python of the local venv: `KINO_PYTHON` or `<workspace>/.venv/bin/python`. Missing = test failure.
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("KINO_PYTHON") {
        return PathBuf::from(p);
    }
    let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let p = ws.join(".venv/bin/python");
    assert!(
        p.exists(),
        "no Python venv at {} (set KINO_PYTHON or run tools/setup)",
        p.display()
    );
    p
}

/// Runs the independent reader on `file`; its JSON report.
pub fn python_check(file: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mcap_check.py");
    let out = std::process::Command::new(python())
        .arg(&script)
        .arg(file)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "independent reader failed on {} (run tools/setup if the mcap package is missing):\n{}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
