//! `kino demo`, the project's main job, end to end: the whole microkernel (kinematic plant, control, retarget, path
//! planner, executive, recorder, and the VLM gateway when a VLM planner is configured) completes the box and the
//! bucket tasks; a local server speaking the real Ollama / OpenAI-compatible protocols stands in for the VLM; a VLM
//! that hangs for 30 s in the middle of the task neither perturbs the loop nor loses the task.

use std::process::Command;

use rt_tests::bin;
use serde_json::Value;

fn run_json(args: &[&str]) -> Value {
    let out = Command::new(bin("kino"))
        .args(args)
        .output()
        .expect("running kino");
    assert!(
        out.status.success(),
        "kino {args:?} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "kino {args:?} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn scratch(tag: &str) -> String {
    let d = std::env::temp_dir().join(format!("kino_demo_test_{tag}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d.display().to_string()
}

/// Every stage of the task ran, in order, and succeeded; the object ended within the paper's 0.3 m; the loop never
/// allocated.
fn assert_task_done(v: &Value, stages: &[&str]) {
    assert_eq!(v["task_complete"], true, "{v:#}");
    assert_eq!(v["success"], true, "{v:#}");
    let err = v["object_error_m"].as_f64().expect("object error");
    assert!(err <= 0.3, "object error {err} m");
    assert_stages_in_order(v, stages);
    assert_eq!(v["control"]["loop_allocations"], 0, "{:#}", v["control"]);
    assert_eq!(
        v["control"]["safety_interventions"], 0,
        "{:#}",
        v["control"]
    );
}

/// By the backend's own report (its physics, not a goal): the box ended within the paper's 0.3 m of the target,
/// standing upright.
fn assert_put_down_upright_by_the_physics(v: &Value) {
    let err = v["backend_object_error_m"]
        .as_f64()
        .expect("backend_object_error_m");
    assert!(
        err <= 0.3,
        "the box ended {err} m from the target in physics"
    );
    let tilt = v["backend_object_tilt_deg"]
        .as_f64()
        .expect("backend_object_tilt_deg");
    assert!(tilt < 5.0, "the box stands upright: tilt {tilt}°");
}

/// Each of `stages` has a successful keyframe, in this order.
fn assert_stages_in_order(v: &Value, stages: &[&str]) {
    let names: Vec<&str> = v["keyframes"]
        .as_array()
        .expect("keyframes")
        .iter()
        .filter(|k| k["succeeded"] == true)
        .map(|k| k["name"].as_str().unwrap())
        .collect();
    let mut it = names.iter();
    for s in stages {
        assert!(
            it.any(|n| n.contains(s)),
            "stage {s:?} missing or out of order in {names:?}: {v:#}"
        );
    }
}

const BOX_STAGES: [&str; 7] = [
    "approach", "pick", "lift", "carry", "place", "release", "stand",
];
/// The bucket is picked with one hand: its pick stage is a reach.
const BUCKET_STAGES: [&str; 7] = [
    "approach", "reach", "lift", "carry", "place", "release", "stand",
];

#[test]
fn the_demo_completes_the_box_task_with_the_builtin_planner_and_records_the_run() {
    let dir = scratch("box");
    let v = run_json(&["demo", "--json", "--sim", "kinematic", "--run-dir", &dir]);
    assert_task_done(&v, &BOX_STAGES);
    assert_eq!(v["planner"]["kind"], "builtin");
    let rec = v["recording"]
        .as_str()
        .expect("the demo records by default");
    let info = run_json(&["inspect", rec, "--json"]);
    let topics = info["topics"].as_array().expect("topics");
    let count = |name: &str| {
        topics
            .iter()
            .filter(|t| t["topic"].as_str().unwrap_or("").contains(name))
            .map(|t| t["count"].as_u64().unwrap_or(0))
            .sum::<u64>()
    };
    assert!(count("robot_state") > 1000, "{info:#}");
    assert!(count("goal") > 0, "{info:#}");
}

#[test]
fn the_demo_completes_the_bucket_task_with_the_builtin_planner() {
    let dir = scratch("bucket");
    let v = run_json(&[
        "demo",
        "--json",
        "--no-record",
        "--sim",
        "kinematic",
        "--object",
        "bucket",
        "--run-dir",
        &dir,
    ]);
    assert_task_done(&v, &BUCKET_STAGES);
    assert!(v["recording"].is_null());
}

/// The facts of one run through the local VLM server, as `kino bench planner --end-to-end` reports them.
fn assert_vlm_run(r: &Value) {
    assert_eq!(r["success"], true, "{r:#}");
    assert_eq!(r["task_complete"], true, "{r:#}");
    assert_eq!(r["planner"]["fallback_used"], false, "{r:#}");
    assert_eq!(r["planner"]["invalid_replies"], 0, "{r:#}");
    assert_eq!(r["requests_with_shape_errors"], 0, "{r:#}");
    assert!(r["server_requests"].as_u64().unwrap() >= 7, "{r:#}");
    assert_eq!(r["control"]["loop_allocations"], 0, "{r:#}");
    assert_eq!(r["control"]["safety_interventions"], 0, "{r:#}");
    // The loop damps only for stale states (this VM stalls the whole guest for tens of ms), never for a planner.
    assert_eq!(r["damping_after_stand_up"]["other"], 0, "{r:#}");
}

#[test]
fn an_openai_compatible_local_server_standing_in_for_the_vlm_completes_the_bucket_task() {
    let v = run_json(&[
        "bench",
        "planner",
        "--requests",
        "5",
        "--end-to-end",
        "--protocol",
        "openai",
        "--object",
        "bucket",
        "--stall-s",
        "0",
        "--json",
    ]);
    let e = &v["end_to_end"];
    assert_vlm_run(&e["without_stall"]);
    assert!(e["with_stall"].is_null());
}

#[test]
fn a_vlm_that_hangs_for_30_s_mid_task_holds_the_goal_leaves_the_loop_alone_and_the_task_completes()
{
    let v = run_json(&[
        "bench",
        "planner",
        "--requests",
        "5",
        "--end-to-end",
        "--protocol",
        "ollama",
        "--stall-s",
        "30",
        "--stall-at",
        "3",
        "--json",
    ]);
    let e = &v["end_to_end"];
    let (base, stall) = (&e["without_stall"], &e["with_stall"]);
    assert_vlm_run(base);
    assert_vlm_run(stall);
    // The hang cost the executive one failed request (the gateway's timeouts), never the fallback.
    assert!(
        stall["planner"]["failures"].as_u64().unwrap() >= 1,
        "{stall:#}"
    );
    assert_eq!(base["planner"]["failures"], 0, "{base:#}");
    // The goal in force when the VLM hung stayed the loop's goal through the hang.
    let hold = stall["longest_goal_hold_s"].as_f64().unwrap();
    assert!(hold >= 29.0, "longest goal hold {hold} s");
    assert!(
        base["longest_goal_hold_s"].as_f64().unwrap() < 15.0,
        "{base:#}"
    );
    let (ws, wb) = (
        stall["wall_s"].as_f64().unwrap(),
        base["wall_s"].as_f64().unwrap(),
    );
    assert!(ws >= wb + 25.0, "with the hang {ws} s, without {wb} s");
    // The loop ran at its rate through the hang: ticks follow wall time (≥ 80 % of 500 Hz over the run).
    let ticks = stall["control"]["ticks"].as_f64().unwrap();
    assert!(ticks >= 0.8 * 500.0 * (ws - 5.0), "{ticks} ticks in {ws} s");
}

#[test]
fn on_mujoco_physics_the_walking_policy_takes_the_robot_to_the_bucket_and_the_reach_it_cannot_do_is_reported_failed(
) {
    // The released G1 policy only walks (12 DoF, no arms): the approach stage (a walk through the path planner's
    // waypoints) must succeed on physics, and the reach stage — which needs arms — must be reported as failed,
    // never as done. The bucket, not the box: the box task's approach pose is 4 cm from the box's face, so the
    // 12-DoF robot's feet push the box and it ends 0.09–0.14 m from its goal, across the executive's 0.12 m
    // tolerance; the bucket's approach leaves room to stand (0.03–0.05 m). Lockstep, so a loaded host slows the
    // run down instead of changing it.
    let dir = scratch("mujoco");
    let v = run_json(&[
        "demo",
        "--json",
        "--no-record",
        "--sim",
        "mujoco",
        "--mujoco-robot",
        "g1-walk12",
        "--object",
        "bucket",
        "--timeout-s",
        "60",
        "--run-dir",
        &dir,
    ]);
    let ks = v["keyframes"].as_array().expect("keyframes");
    let approach = ks
        .iter()
        .find(|k| k["name"] == "approach_bucket" && k["succeeded"] == true)
        .unwrap_or_else(|| panic!("no successful approach: {v:#}"));
    assert!(
        approach["root_err_m"].as_f64().unwrap() <= 0.12,
        "{approach:#}"
    );
    let reaches: Vec<_> = ks
        .iter()
        .filter(|k| k["name"] == "reach_bucket_right_hand")
        .collect();
    assert!(
        !reaches.is_empty() && reaches.iter().all(|k| k["succeeded"] == false),
        "{v:#}"
    );
    assert_eq!(v["success"], false, "{v:#}");
    assert_eq!(v["control"]["loop_allocations"], 0, "{v:#}");
    // The loop stayed in the policy after standing up (damping only for this VM's stalls of the whole guest; a
    // fall would show as damping for the reason "fallen").
    let tl = v["control"]["timeline"].as_array().unwrap();
    assert!(
        tl.iter()
            .all(|e| e[2] != "Damping" || e[3] == "state_stale" || e[3] == "startup"),
        "{tl:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn by_default_the_demo_runs_physics_where_the_g1_carries_the_box_to_the_target_and_puts_it_down_upright(
) {
    // No backend flag: the 29-DoF G1 in MuJoCo (lockstep), the holosoma walking policy for the walks and the
    // whole-body keyframe controller for the manipulation stages. Every stage is judged by the executive from what
    // the backend measured: the pick by both hands touching the box (MuJoCo's contacts), the lift by the box held
    // (off the floor, touched by nothing but the robot), the place by where the box is — never from the goal that
    // was sent; the figures below are the physics' own (the backend's report), not the runtime's.
    let dir = scratch("physics");
    let v = run_json(&["demo", "--json", "--timeout-s", "90", "--run-dir", &dir]);
    assert_eq!(v["backend"], "mujoco", "{v:#}");
    assert!(
        v["robot"]
            .as_str()
            .is_some_and(|r| r.ends_with("g1_mjlab_nomesh.xml")),
        "{v:#}"
    );
    assert_stages_in_order(&v, &BOX_STAGES);
    assert_eq!(v["task_complete"], true, "{v:#}");
    assert_eq!(v["success"], true, "{v:#}");
    assert_eq!(v["fell"], false, "{v:#}");
    let root = v["root_error_m"].as_f64().expect("root_error_m");
    assert!(root <= 0.3, "the robot ended {root} m from its final goal");
    assert_put_down_upright_by_the_physics(&v);
    let lift = v["backend_object_lift_max_m"]
        .as_f64()
        .expect("backend_object_lift_max_m");
    assert!(lift >= 0.1, "the box was lifted {lift} m");
    assert_eq!(v["invalid_commands"], 0, "{v:#}");
    assert_eq!(v["control"]["loop_allocations"], 0, "{v:#}");
    // The video a person watches: an animated GIF of the recorded run.
    let video = v["video"].as_str().expect("the demo writes a video");
    let bytes = std::fs::read(video).expect("the video file");
    assert!(
        bytes.starts_with(b"GIF89a") && bytes.len() > 100_000,
        "{video}: {} bytes",
        bytes.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_perception_in_the_loop_the_g1_finds_the_box_by_its_tags_and_carries_it_to_the_target_in_physics(
) {
    // The object state the runtime uses comes from the perception process (the head camera's AprilTags, the hands'
    // hold while the box is carried), the simulator's truth going only to the evaluation topic; the physics runs in
    // lockstep paced to the wall clock, since camera and detector run on it (~45 s here). The executive judges the
    // stages from the perceived state; where the box ended is checked against the physics' own pose.
    let dir = scratch("perception");
    let v = run_json(&[
        "demo",
        "--json",
        "--perception",
        "--no-record",
        "--timeout-s",
        "120",
        "--run-dir",
        &dir,
    ]);
    assert_eq!(v["object_source"], "perception", "{v:#}");
    assert_stages_in_order(&v, &BOX_STAGES);
    assert_eq!(v["task_complete"], true, "{v:#}");
    assert_eq!(v["success"], true, "{v:#}");
    let lift = v["backend_object_lift_max_m"]
        .as_f64()
        .expect("backend_object_lift_max_m");
    assert!(lift >= 0.2, "the box was lifted {lift} m in physics: {v:#}");
    assert_put_down_upright_by_the_physics(&v);
    assert_eq!(v["control"]["loop_allocations"], 0, "{v:#}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_physics_demo_stopped_by_sigterm_mid_task_exits_at_once_with_its_summary_and_renders_no_video()
{
    // A person (or systemd, or `kino eval` ending) stops the demo mid-task: it stops its processes, prints the
    // summary of what happened so far, with the figures from the recording, and skips the video (minutes of
    // rendering after being asked to stop looked hung).
    let dir = scratch("sigterm");
    let child = Command::new(bin("kino"))
        .args(["demo", "--json", "--timeout-s", "90", "--run-dir", &dir])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("running kino demo");
    // Once the first goal is out (the robot has stood up and walks toward the box; lockstep physics runs the whole
    // task in ~10 s of wall time here), 1 s on.
    let log = std::path::Path::new(&dir).join("logs/executive.log");
    let t0 = std::time::Instant::now();
    while !std::fs::read_to_string(&log).is_ok_and(|l| l.contains(" goal(s)")) {
        assert!(t0.elapsed().as_secs() < 120, "no goal planned in 120 s");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    std::thread::sleep(std::time::Duration::from_secs(1));
    kino_launch::child::signal(child.id(), kino_launch::child::Signal::SIGTERM).expect("SIGTERM");
    let t = std::time::Instant::now();
    let out = child.wait_with_output().expect("kino demo exits");
    let took = t.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}: {stderr}", out.status);
    // The supervisor gives each process 3 s (the recorder 20 s) to stop; rendering would take minutes.
    assert!(
        took < 40.0,
        "kino demo took {took:.1} s to exit after SIGTERM: {stderr}"
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("the summary, as JSON");
    assert_eq!(v["task_complete"], false, "{v:#}");
    assert!(v["video"].is_null(), "{v:#}");
    assert!(stderr.contains("no video rendered"), "{stderr}");
    assert_eq!(v["fell"], false, "figures from the recording: {v:#}");
    assert!(!v["keyframes"].as_array().unwrap().is_empty(), "{v:#}");
    let _ = std::fs::remove_dir_all(&dir);
}
