//! End to end over the bus: the `vlm_gateway serve` process against a loopback test server, asked the way the
//! executive asks (`kino_executive::VlmBusPlanner`, and raw VlmRequest/VlmReply for the statuses), on a private bus
//! root. Here rather than in either service: it joins two services, which do not depend on each other.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ipc_schemas::{source, status, CameraFrame, Text, VlmReply, VlmRequest};
use kino_bus::Bus;
use kino_executive::{Planner, PlannerContext, PlannerError, VlmBusPlanner};
use kino_vlm_gateway::testserver::{Behaviour, Fault, MockConfig, MockServer, Policy, Protocol};
use kino_vlm_gateway::GatewayConfig;

const NAMES: [&str; 3] = ["walk_to_box", "crouch_to_pick_box", "lift_box"];

/// A scratch directory for one test's files.
fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("kino_gw_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn root(tag: &str) -> String {
    format!("t_gw_{tag}_{}", std::process::id())
}

/// Writes the keyframes file and a gateway config with short limits for `spec`.
fn files(dir: &std::path::Path, spec: &str, attempt_ms: u64, total_ms: u64) -> (String, String) {
    let kf: Vec<serde_json::Value> = NAMES
        .iter()
        .map(|n| serde_json::json!({"name": n, "description": format!("The {n} stage.")}))
        .collect();
    let kf_path = dir.join("keyframes.json");
    std::fs::write(&kf_path, serde_json::to_string(&kf).unwrap()).unwrap();
    let mut cfg = GatewayConfig::from_planner_spec(spec).unwrap();
    cfg.attempt_timeout = Duration::from_millis(attempt_ms);
    cfg.total_timeout = Duration::from_millis(total_ms);
    cfg.max_retries = 0;
    cfg.self_test_timeout = Duration::from_secs(5);
    let cfg_path = dir.join("gateway.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    (
        kf_path.display().to_string(),
        cfg_path.display().to_string(),
    )
}

/// The gateway process; stopped with SIGTERM (and killed if it does not stop) when dropped.
struct Gateway {
    child: Child,
    stdout: mpsc::Receiver<String>,
}

impl Gateway {
    fn start(root: &str, spec: &str, keyframes: &str, config: &str) -> Gateway {
        let mut child = Command::new(rt_tests::bin("vlm_gateway"))
            // The supervisor's order: the global --root before the subcommand.
            .args([
                "--root",
                root,
                "serve",
                "--planner",
                spec,
                "--keyframes",
                keyframes,
                "--config",
                config,
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("vlm_gateway starts");
        let out = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Gateway { child, stdout: rx }
    }

    /// Waits for the "ready" line (printed after the self-test).
    fn wait_ready(&self) {
        let deadline = Instant::now() + Duration::from_secs(20);
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.stdout.recv_timeout(left) {
                Ok(line) if line.starts_with("ready:") => return,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        panic!("vlm_gateway did not report ready within 20 s");
    }

    /// SIGTERM, then the exit status within `limit`.
    fn stop(mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Publishes one camera frame from a thread with a stack large enough for the 900 kB message, and keeps the
/// publisher alive until the returned sender is dropped.
fn publish_camera(root: String, width: u32, height: u32) -> mpsc::Sender<()> {
    let (done_tx, done_rx) = mpsc::channel::<()>();
    let (sent_tx, sent_rx) = mpsc::channel::<()>();
    std::thread::Builder::new()
        .stack_size(32 << 20)
        .spawn(move || {
            let bus = Bus::new(&root, "test_camera", source::TEST).unwrap();
            let mut publ = bus.publisher::<CameraFrame>().unwrap();
            let mut frame = Box::<CameraFrame>::default();
            frame.width = width;
            frame.height = height;
            for (i, b) in frame.data[..(width * height * 3) as usize]
                .iter_mut()
                .enumerate()
            {
                *b = (i % 251) as u8;
            }
            publ.publish(&frame).unwrap();
            sent_tx.send(()).unwrap();
            let _ = done_rx.recv();
        })
        .unwrap();
    sent_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("camera frame published");
    done_tx
}

fn ctx_after(previous: &str, succeeded: bool) -> PlannerContext {
    PlannerContext {
        previous_keyframe: Some(previous.into()),
        previous_finished: true,
        previous_succeeded: succeeded,
        target_object: Some([2.5, 1.0, 0.2, 0.0]),
        ..Default::default()
    }
}

#[test]
fn served_requests_get_validated_choices_and_the_model_sees_the_executive_context_and_the_camera() {
    let server = MockServer::start(MockConfig::new(
        Protocol::Ollama,
        Policy::script([
            // The self-test's probe: an in-library answer shows the schema is enforced.
            Behaviour::answer("walk_to_box", false, false),
            Behaviour::answer("walk_to_box", false, false),
            Behaviour::answer("crouch_to_pick_box", true, false),
            Behaviour::Fault(Fault::OutOfEnum),
            Behaviour::answer("lift_box", true, true),
        ]),
    ))
    .unwrap();
    let spec = server.planner_spec("mock-model");
    let dir = scratch("ok");
    let (kf, cfg) = files(&dir, &spec, 2000, 3000);
    let root = root("ok");
    let gw = Gateway::start(&root, &spec, &kf, &cfg);
    gw.wait_ready();

    let bus = Bus::new(&root, "test_executive", source::TEST).unwrap();
    let mut planner = VlmBusPlanner::new(&bus, Duration::from_secs(10)).unwrap();
    let first = planner
        .next("Pick up the box.", &PlannerContext::default())
        .unwrap();
    assert_eq!(
        (
            first.keyframe.as_str(),
            first.object_to_manipulate,
            first.task_complete
        ),
        ("walk_to_box", false, false)
    );

    let camera = publish_camera(root.clone(), 64, 48);
    let second = planner
        .next("Pick up the box.", &ctx_after("walk_to_box", true))
        .unwrap();
    assert_eq!(
        (second.keyframe.as_str(), second.object_to_manipulate),
        ("crouch_to_pick_box", true)
    );

    // An out-of-library answer never reaches the executive as a choice.
    match planner.next("Pick up the box.", &ctx_after("crouch_to_pick_box", true)) {
        Err(PlannerError::InvalidReply(msg)) => assert!(msg.contains("INVALID_REPLY"), "{msg}"),
        other => panic!("expected an invalid reply, got {other:?}"),
    }
    let fourth = planner
        .next("Pick up the box.", &ctx_after("crouch_to_pick_box", true))
        .unwrap();
    assert_eq!(
        (fourth.keyframe.as_str(), fourth.task_complete),
        ("lift_box", true)
    );
    drop(camera);

    let chats: Vec<_> = server
        .requests()
        .into_iter()
        .filter(|r| !r.preload)
        .collect();
    assert_eq!(chats.len(), 5, "self-test + four planning requests");
    assert_eq!(chats[1].instruction(), Some("Pick up the box."));
    let c1 = chats[1].planner_context().expect("the context parses back");
    assert_eq!(c1.previous_keyframe, None);
    assert!(c1.goal_errors.is_none());
    let c2 = chats[2].planner_context().unwrap();
    assert_eq!(c2.previous_keyframe.as_deref(), Some("walk_to_box"));
    assert!(c2.previous_finished && c2.previous_succeeded);
    assert_eq!(c2.target_object, Some([2.5, 1.0, 0.2, 0.0]));
    assert!(
        chats[1].image_sizes.is_empty(),
        "no camera frame yet: no image"
    );
    assert_eq!(
        chats[2].image_sizes,
        vec![(64, 48)],
        "the latest camera frame is attached"
    );
    assert_eq!(
        chats[2].enum_names.as_deref().map(|n| n.len()),
        Some(NAMES.len())
    );

    let status = gw.stop(Duration::from_secs(5)).expect("stops on SIGTERM");
    assert!(status.success(), "{status:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_stalled_server_yields_a_typed_timeout_within_the_limit_and_the_request_behind_it_is_still_served(
) {
    let server = MockServer::start(MockConfig::new(
        Protocol::Ollama,
        Policy::script([
            Behaviour::answer("walk_to_box", false, false),
            Behaviour::Fault(Fault::Stall(Duration::from_secs(30))),
            Behaviour::answer("lift_box", true, false),
        ]),
    ))
    .unwrap();
    let spec = server.planner_spec("mock-model");
    let dir = scratch("stall");
    let total_ms = 800;
    let (kf, cfg) = files(&dir, &spec, 600, total_ms);
    let root = root("stall");
    let gw = Gateway::start(&root, &spec, &kf, &cfg);
    gw.wait_ready();

    let bus = Bus::new(&root, "test_executive", source::TEST).unwrap();
    let mut requests = bus.publisher::<VlmRequest>().unwrap();
    let mut replies = bus.subscriber::<VlmReply>().unwrap();
    let ctx = serde_json::to_string(&PlannerContext::default()).unwrap();
    let req = |id: u64| VlmRequest {
        request_id: id,
        instruction: Text::new("Pick up the box.").unwrap(),
        context_json: Text::new(&ctx).unwrap(),
        ..Default::default()
    };
    let t0 = Instant::now();
    requests.publish(&req(41)).unwrap();
    // The second request arrives while the first one is stalled.
    std::thread::sleep(Duration::from_millis(50));
    requests.publish(&req(42)).unwrap();

    let first = replies.wait_for(Duration::from_secs(10), Duration::from_millis(2), |r| {
        r.request_id == 41
    });
    let t_first = t0.elapsed();
    let first = first.expect("a reply to the stalled request");
    assert_eq!(first.status, status::TIMEOUT, "{:?}", first.error);
    assert!(
        first.error.as_str().unwrap().contains("timed out"),
        "{:?}",
        first.error
    );
    assert_eq!(
        first.keyframe.as_str(),
        Some(""),
        "a failure carries no keyframe"
    );
    // The gateway's total limit plus scheduling slack on a loaded machine.
    assert!(
        t_first < Duration::from_millis(total_ms) + Duration::from_millis(1500),
        "{t_first:?}"
    );
    assert!(
        first.latency_us >= 500_000,
        "latency_us {}",
        first.latency_us
    );

    let second = replies.wait_for(Duration::from_secs(10), Duration::from_millis(2), |r| {
        r.request_id == 42
    });
    let second = second.expect("the queued request is served after the stall");
    assert_eq!(second.status, status::OK, "{:?}", second.error);
    assert_eq!(second.keyframe.as_str(), Some("lift_box"));
    assert_eq!(second.keyframe_index, 2);
    assert_eq!(second.object_to_manipulate, 1);
    assert!(second.latency_us > 0);

    // A request whose context is not the executive's JSON is refused without asking the model.
    let mut bad = req(43);
    bad.context_json = Text::new("{\"previous_keyframe\": 7}").unwrap();
    requests.publish(&bad).unwrap();
    let third = replies.wait_for(Duration::from_secs(10), Duration::from_millis(2), |r| {
        r.request_id == 43
    });
    assert_eq!(third.expect("a reply").status, status::INVALID_INPUT);
    assert_eq!(server.requests().iter().filter(|r| !r.preload).count(), 3);

    let status = gw.stop(Duration::from_secs(5)).expect("stops on SIGTERM");
    assert!(status.success(), "{status:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_server_that_cannot_be_reached_fails_the_self_test_and_the_process_never_reports_ready() {
    // A port nobody listens on: bind, read the port, close.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let spec = format!("ollama:http://127.0.0.1:{port}#mock-model");
    let dir = scratch("down");
    let (kf, cfg) = files(&dir, &spec, 500, 800);
    let root = root("down");
    let mut gw = Gateway::start(&root, &spec, &kf, &cfg);
    let deadline = Instant::now() + Duration::from_secs(15);
    let status = loop {
        if let Some(s) = gw.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the gateway kept running without a server"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(!status.success());
    let printed: Vec<String> = gw.stdout.try_iter().collect();
    assert!(
        printed.iter().all(|l| !l.starts_with("ready")),
        "{printed:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
