//! The request–response handler, and the `path_planner` process answering over the bus.

use ipc_schemas::{path_kind, status, PathRequest, PathResponse, Topic};
use kino_path_planner::{handle_request, Limits, PathService};
use std::time::Duration;

fn req(start: [f32; 3], goal: [f32; 3]) -> PathRequest {
    PathRequest {
        request_id: 42,
        start,
        goal,
        ..Default::default()
    }
}

#[test]
fn a_valid_request_gets_goals_ending_exactly_at_the_goal() {
    let r = handle_request(&req([0.0, 0.0, 0.0], [3.0, -2.0, 2.5]));
    assert_eq!(r.status, status::OK, "{:?}", r.error);
    assert_eq!(r.request_id, 42);
    assert_eq!(r.kind, path_kind::DUBINS);
    assert_eq!(r.num_segments, 3);
    let word = std::str::from_utf8(&r.word[..3]).unwrap();
    assert!(
        ["LSL", "LSR", "RSL", "RSR", "RLR", "LRL"].contains(&word),
        "{word}"
    );
    assert!((r.segments_m.iter().sum::<f32>() - r.length_m).abs() < 1e-4);
    let n = r.num_goals as usize;
    assert!(n >= 2);
    assert_eq!(r.goals[n - 1], [3.0, -2.0, 2.5]);
    assert!(r.goals[n..].iter().all(|g| *g == [0.0; 3]));
}

#[test]
fn a_straight_request_is_an_arc_without_a_word() {
    let r = handle_request(&req([1.0, 1.0, 0.0], [2.5, 1.0, 0.0]));
    assert_eq!(
        (r.status, r.kind, r.num_segments, r.word),
        (status::OK, path_kind::ARC, 1, [0; 4])
    );
    assert_eq!(r.num_goals, 1);
}

#[test]
fn bad_requests_get_typed_statuses_and_a_message_instead_of_a_panic() {
    let cases = [
        (
            req([f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0]),
            status::NON_FINITE_INPUT,
            "start.x",
        ),
        (
            req([0.0, 0.0, 0.0], [1.0, f32::INFINITY, 0.0]),
            status::NON_FINITE_INPUT,
            "goal.y",
        ),
        (
            PathRequest {
                max_curvature: -1.0,
                ..req([0.0; 3], [1.0, 0.0, 0.0])
            },
            status::LIMITS_OUT_OF_RANGE,
            "max_curvature",
        ),
        (
            PathRequest {
                max_curvature: f32::NAN,
                ..req([0.0; 3], [1.0, 0.0, 0.0])
            },
            status::NON_FINITE_INPUT,
            "max_curvature",
        ),
        (
            PathRequest {
                max_step: 100.0,
                ..req([0.0; 3], [1.0, 0.0, 0.0])
            },
            status::LIMITS_OUT_OF_RANGE,
            "max_displacement_m",
        ),
        (
            PathRequest {
                sample_step: 1.0,
                ..req([0.0; 3], [1.0, 0.0, 0.0])
            },
            status::LIMITS_OUT_OF_RANGE,
            "sample_step_m",
        ),
        (
            req([0.0; 3], [1e5, 0.0, 0.0]),
            status::INVALID_INPUT,
            "goal.x",
        ),
        (
            req([0.0; 3], [80.0, 0.0, 0.0]),
            status::TOO_MANY_GOALS,
            "goals",
        ),
    ];
    for (r, code, word) in cases {
        let resp = handle_request(&r);
        let msg = resp.error.as_str().unwrap();
        assert_eq!(resp.status, code, "{msg}");
        assert!(msg.contains(word), "{msg:?} should name {word}");
        assert_eq!((resp.kind, resp.num_goals), (path_kind::NONE, 0));
    }
}

#[test]
fn request_limits_override_the_defaults_and_zero_keeps_them() {
    let mut s = PathService::new(Limits::default()).unwrap();
    let base = req([0.0; 3], [6.0, 0.0, 0.0]);
    assert_eq!(s.handle(&base).num_goals, 3);
    assert_eq!(
        s.handle(&PathRequest {
            max_step: 1.0,
            ..base
        })
        .num_goals,
        6
    );
    // A failed request does not change what the next one gets.
    assert_eq!(
        s.handle(&PathRequest {
            max_step: -1.0,
            ..base
        })
        .status,
        status::LIMITS_OUT_OF_RANGE
    );
    assert_eq!(s.handle(&base).num_goals, 3);
}

#[test]
fn the_path_planner_process_answers_requests_over_the_bus_and_stops_cleanly_on_sigterm() {
    let root = format!("pathtest{}", std::process::id());
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_path_planner"))
        .args(["--root", &root])
        .spawn()
        .expect("start path_planner");
    let bus = kino_bus::Bus::new(&root, "path_test_client", ipc_schemas::source::TEST).unwrap();
    let client = bus
        .client::<PathRequest, PathResponse>(Topic::Path)
        .unwrap();
    // The server may not be up yet: retry the first call until it answers.
    let mut good = None;
    for _ in 0..100 {
        if let Ok(r) = client.call(&req([0.0; 3], [2.0, 2.0, 1.0]), Duration::from_millis(100)) {
            good = Some(r);
            break;
        }
    }
    let good = good.expect("path_planner answered within 10 s");
    assert_eq!(good.status, status::OK);
    assert_eq!(good.goals[good.num_goals as usize - 1], [2.0, 2.0, 1.0]);
    let bad = client
        .call(&req([f32::NAN; 3], [0.0; 3]), Duration::from_secs(5))
        .unwrap();
    assert_eq!(bad.status, status::NON_FINITE_INPUT);
    // SAFETY: kill(2) on the pid of the child this test spawned and has not yet reaped.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let exit = child.wait().unwrap();
    assert!(exit.success(), "{exit:?}");
}
