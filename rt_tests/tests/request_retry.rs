//! A request in flight to a planner that is killed with SIGKILL is answered by the planner's restarted instance
//! (the client sends it again once the dead server is swept and a new one is on the service), well within the
//! caller's timeout.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ipc_schemas::{source, PathRequest, PathResponse, Topic};
use rt_tests::unique_root;

fn server(root: &str, mode: &str) -> (Child, BufReader<std::process::ChildStdout>) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_path_server"))
        .args([root, mode])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(c.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready");
    (c, out)
}

#[test]
fn a_request_held_by_a_killed_planner_is_answered_by_its_restarted_instance() {
    let root = unique_root("req_retry");
    let (mut held, mut held_out) = server(&root, "hold");
    let timeout = Duration::from_secs(20);
    let caller = {
        let root = root.clone();
        std::thread::spawn(move || {
            let bus = kino_bus::Bus::new(&root, "caller", source::TEST).unwrap();
            let client = bus
                .client::<PathRequest, PathResponse>(Topic::Path)
                .unwrap();
            let t0 = Instant::now();
            let r = client.call(
                &PathRequest {
                    request_id: 7,
                    ..Default::default()
                },
                timeout,
            );
            (r, t0.elapsed())
        })
    };
    // The first server has taken the request and will never answer it.
    let mut line = String::new();
    held_out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "holding 7");
    held.kill().unwrap();
    held.wait().unwrap();
    // What the supervisor does before it restarts a crashed process.
    let (swept, failed) = kino_bus::sweep_dead_nodes(&root);
    assert_eq!((swept, failed), (1, 0), "the killed server's node is swept");
    let (mut again, _out) = server(&root, "answer");
    let (r, took) = caller.join().unwrap();
    let _ = again.kill();
    let _ = again.wait();
    let resp = r.expect("answered by the restarted server");
    assert_eq!(resp.request_id, 7);
    assert_eq!(resp.length_m, 42.0, "the answer is the new server's");
    assert!(
        took < Duration::from_secs(10),
        "answered {took:?} after the call, not at its {timeout:?} timeout"
    );
    kino_bus::remove_root(&root);
}
