//! MuJoCo physics driven by the `control` process over the bus, exactly as the robot would be: the `sim` process
//! (MuJoCo backend, 12-DoF reference scene) and `control` running the released G1 walking policy, with the goal
//! pose published on the bus (`kino sim bus-walk`). In real time, the core issue's fault helpers beside the loop
//! must not change the walk.

use std::process::Command;

use rt_tests::bin;
use serde_json::Value;

use kino_rt::shared_dir as shared;

fn bus_walk(goal: &str, seconds: &str, extra: &[&str]) -> Value {
    let s = shared();
    let mut cmd = Command::new(bin("kino"));
    cmd.args(["sim", "bus-walk"]);
    if !extra.contains(&"--model") {
        cmd.arg("--model").arg(s.join("robots/g1_12dof/scene.xml"));
    }
    let out = cmd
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
fn the_29_dof_g1_with_its_upper_body_held_walks_to_the_pose_under_the_control_process() {
    // The 29-DoF MJCF with armature (scenes/g1_29dof.toml) and the waist held stiffer than on the real robot (kd 15,
    // the simulation fix measured in shared/policies/g1_locomotion/sim2sim_29dof.json), through control's
    // --held-gains.
    let scenes = concat!(env!("CARGO_MANIFEST_DIR"), "/../runtime/sim_mujoco/scenes");
    let robot = shared().join("robots/g1/g1_mjlab_nomesh.xml");
    let v = bus_walk(
        "3,0,0",
        "12",
        &[
            "--lockstep",
            "--held-gains",
            "waist=/15",
            "--model",
            &format!("{scenes}/g1_flat.xml"),
            "--robot",
            robot.to_str().unwrap(),
            "--robot-config",
            &format!("{scenes}/g1_29dof.toml"),
        ],
    );
    assert_walked(&v);
    let miss = v["distance_to_goal_m"].as_f64().unwrap();
    assert!(miss <= 0.3, "ended {miss} m from the goal: {v:#}");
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

#[test]
fn the_mujoco_backend_publishes_the_third_person_and_the_head_camera_on_the_bus() {
    // A camera frame is ~1 MB by value: run where the stack has room for a few.
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(camera_frame_check)
        .unwrap()
        .join()
        .unwrap();
}

fn camera_frame_check() {
    use ipc_schemas::CameraFrame;
    let root = rt_tests::unique_root("mjcam");
    let bus = kino_bus::Bus::new(&root, "camera-test", ipc_schemas::source::TEST).unwrap();
    let mut frames = bus.subscriber::<CameraFrame>().unwrap();
    let mut sim = Command::new(bin("sim"))
        .args(["--root", &root, "--backend", "mujoco", "--scene"])
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../runtime/sim_mujoco/scenes/g1_box_bucket.xml"
        ))
        .arg("--robot")
        .arg(shared().join("robots/g1_12dof/g1_12dof.xml"))
        .args([
            "--camera-hz",
            "2",
            "--camera-size",
            "160x120",
            "--head-camera",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starting sim");
    // Both cameras share the topic, each frame tagged with its camera.
    let mut third = None;
    let mut head = false;
    let _ = rt_tests::wait_until(std::time::Duration::from_secs(60), || {
        while let Ok(Some(f)) = frames.next() {
            match f.camera {
                ipc_schemas::camera_id::THIRD_PERSON => third = Some(f),
                ipc_schemas::camera_id::HEAD => head = true,
                other => panic!("a frame of unknown camera {other}"),
            }
        }
        (third.is_some() && head).then_some(())
    });
    kino_launch::child::terminate(&sim);
    let _ = sim.wait();
    assert!(head, "no head camera frame within 60 s");
    let f = third.expect("no third-person camera frame within 60 s");
    assert_eq!((f.width, f.height), (160, 120));
    let px = f.pixels();
    assert_eq!(px.len(), 160 * 120 * 3);
    // A real image: many distinct colours (sky gradient, floor checker, the robot, the box), not a cleared buffer.
    let mut colours: Vec<[u8; 3]> = px.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 200, "{} distinct colours", colours.len());
}
