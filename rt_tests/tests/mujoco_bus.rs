//! MuJoCo physics driven by the `control` process over the bus, exactly as the robot would be: the `sim` process
//! (MuJoCo backend, 12-DoF reference scene) and `control` running the released G1 walking policy, with the goal
//! pose published on the bus (`kino sim bus-walk`). In real time, the core issue's fault helpers beside the loop
//! must not change the walk.

use std::path::PathBuf;
use std::process::Command;

use rt_tests::bin;
use serde_json::Value;

fn shared() -> PathBuf {
    std::env::var_os("KINO_SHARED")
        .map(Into::into)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared").into())
}

fn bus_walk(goal: &str, seconds: &str, extra: &[&str]) -> Value {
    let s = shared();
    let out = Command::new(bin("kino"))
        .args(["sim", "bus-walk", "--model"])
        .arg(s.join("robots/g1_12dof/scene.xml"))
        .arg("--policy")
        .arg(s.join("policies/g1_locomotion/g1_motion_lstm.onnx"))
        .arg("--meta")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../weights/unitree_g1_walking.json"
        ))
        .args(["--goal", goal, "--seconds", seconds, "--json"])
        .args(extra)
        .output()
        .expect("running kino sim bus-walk");
    assert!(
        out.status.success(),
        "bus-walk failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("bus-walk JSON")
}

/// Never fell, the policy took over after the stand-up, the loop never allocated and sent nothing invalid.
fn assert_walked(v: &Value) {
    assert_eq!(v["fell"], false, "{v:#}");
    assert!(v["min_pelvis_z_m"].as_f64().unwrap() >= 0.70, "{v:#}");
    assert!(v["max_tilt_deg"].as_f64().unwrap() <= 10.0, "{v:#}");
    assert!(v["policy_entered_at_s"].as_f64().is_some(), "{v:#}");
    assert_eq!(v["control"]["allocations_in_loop"], 0, "{v:#}");
    assert_eq!(v["control"]["final_mode"], "policy", "{v:#}");
    assert_eq!(v["sim"]["invalid_commands"], 0, "{v:#}");
}

fn distance(v: &Value) -> f64 {
    let d = &v["displacement_m"];
    d[0].as_f64().unwrap().hypot(d[1].as_f64().unwrap())
}

#[test]
fn the_released_policy_under_the_control_process_walks_to_a_pose_3_m_away_in_physics() {
    let v = bus_walk("3,0,0", "12", &["--lockstep"]);
    assert_walked(&v);
    let miss = v["distance_to_goal_m"].as_f64().unwrap();
    assert!(miss <= 0.3, "ended {miss} m from the goal: {v:#}");
    assert_eq!(v["sim"]["backend_damping_steps"], 0, "{v:#}");
}

#[test]
fn killing_planner_processes_a_flood_and_a_cpu_hog_beside_a_real_time_walk_change_nothing() {
    // A far goal: the policy walks at the command limit the whole time, so the distance covered in 12 s measures
    // the walk itself.
    let base = bus_walk("20,0,0", "12", &[]);
    let fault = bus_walk("20,0,0", "12", &["--faults"]);
    assert_walked(&base);
    assert_walked(&fault);
    assert!(
        fault["fault_helper_kills"].as_u64().unwrap() >= 30,
        "{fault:#}"
    );
    let (b, f) = (distance(&base), distance(&fault));
    assert!(b > 3.0, "the undisturbed walk covered only {b} m");
    assert!(
        (f - b).abs() <= 0.10 * b,
        "with the faults {f:.3} m, undisturbed {b:.3} m"
    );
}
