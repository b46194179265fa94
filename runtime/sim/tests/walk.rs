//! The released walking policy in the loop with MuJoCo, lockstep: the 12-DoF reference scene against the
//! reference run, the 29-DoF G1 with the upper body PD-held, and the reference trace's observations.
//! Reference figures: shared/policies/g1_locomotion/{validation_summary.json, sim2sim_29dof.json}.
// The MuJoCo crate's test helpers (paths to the scenes and policies in ../shared) serve these tests too.
#[path = "../../sim_mujoco/tests/common/mod.rs"]
mod common;
use common::*;
use kino_policy::{LoadOptions, Policy};
use kino_sim::walk::{run_schedule, Segment, WalkReport, Walker};
use kino_sim_mujoco::{
    scenes_dir, Armature, Mode, MujocoPlant, PlantOptions, RobotConfig, SceneSpec,
};
use serde_json::Value;

fn policy() -> Policy {
    let meta = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../weights/unitree_g1_walking.json"
    );
    Policy::load_with_contract(
        policy_dir().join("g1_motion_lstm.onnx"),
        meta,
        LoadOptions::default(),
    )
    .unwrap()
}

fn walker_12dof() -> Walker {
    let plant = MujocoPlant::load(
        &SceneSpec::file(scene_12dof()),
        RobotConfig::default(),
        PlantOptions::default(),
    )
    .unwrap();
    Walker::new(plant, policy()).unwrap()
}

fn walker_29dof(cfg: RobotConfig) -> Walker {
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_flat.xml"), robot_29dof());
    let plant = MujocoPlant::load(&scene, cfg, PlantOptions::default()).unwrap();
    Walker::new(plant, policy()).unwrap()
}

/// 10 s with the command, then 5 s of zero command (the reference scenarios).
fn schedule(cmd: [f64; 3]) -> [Segment; 2] {
    [
        Segment {
            seconds: 10.0,
            command: cmd,
        },
        Segment {
            seconds: 5.0,
            command: [0.0; 3],
        },
    ]
}

fn sim2sim() -> Value {
    let text = std::fs::read_to_string(policy_dir().join("sim2sim_29dof.json")).unwrap();
    // The study's writer printed NaN for means over runs that fell early; JSON has no NaN.
    serde_json::from_str(&text.replace("NaN", "null")).unwrap()
}

fn xy(v: &Value) -> [f64; 2] {
    [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()]
}

fn assert_upright(r: &WalkReport, what: &str) {
    assert!(!r.fell, "{what}: fell at {:?}", r.fall_time_s);
    assert!(
        r.min_pelvis_z_m >= 0.70,
        "{what}: pelvis down to {:.3} m",
        r.min_pelvis_z_m
    );
    assert!(
        r.max_tilt_deg <= 10.0,
        "{what}: tilt {:.1}°",
        r.max_tilt_deg
    );
}

fn report(what: &str, r: &WalkReport, reference: &Value) {
    let d = xy(&reference["disp_cmd_xy"]);
    println!(
        "{what}: displacement ({:+.3}, {:+.3}) m vs reference ({:+.3}, {:+.3}); yaw {:+.3} vs {:+.3} rad; tilt ≤ {:.1}° vs {:.1}°; z ≥ {:.3} vs {:.3} m; {:.0}× real time",
        r.displacement_m[0],
        r.displacement_m[1],
        d[0],
        d[1],
        r.yaw_change_rad,
        reference["yaw_at_tcmd"].as_f64().unwrap(),
        r.max_tilt_deg,
        reference["tilt_max"].as_f64().unwrap(),
        r.min_pelvis_z_m,
        reference["z_min"].as_f64().unwrap(),
        r.realtime_factor
    );
}

#[test]
fn the_12dof_reference_walks_forward_within_ten_percent_of_the_reference_run_and_never_falls() {
    let mut w = walker_12dof();
    let r = run_schedule(&mut w, &schedule([0.5, 0.0, 0.0]), Mode::Lockstep);
    report("12-DoF vx 0.5", &r, &sim2sim()["reference_12dof"]["317_vx"]);
    assert_upright(&r, "12-DoF vx 0.5");
    let dist = r.displacement_m[0].hypot(r.displacement_m[1]);
    assert!(
        (dist - 4.61).abs() <= 0.1 * 4.61,
        "walked {dist:.3} m in 10 s, reference 4.61 m"
    );
    assert_eq!(r.steps, 7500);
    assert_eq!(r.policy_steps, 750);
    assert_eq!(
        r.non_foot_contact_steps, 0,
        "only the feet touch the floor, as in the reference run"
    );
}

#[test]
fn the_12dof_reference_walks_sideways_like_the_reference_run() {
    let mut w = walker_12dof();
    let r = run_schedule(&mut w, &schedule([0.0, 0.3, 0.0]), Mode::Lockstep);
    let reference = &sim2sim()["reference_12dof"]["317_vy"];
    report("12-DoF vy 0.3", &r, reference);
    assert_upright(&r, "12-DoF vy 0.3");
    let want = xy(&reference["disp_cmd_xy"]);
    assert!(
        (r.displacement_m[1] - want[1]).abs() <= 0.1 * want[1],
        "y {:.3} m vs {:.3} m",
        r.displacement_m[1],
        want[1]
    );
}

#[test]
fn the_12dof_reference_turns_like_the_reference_run() {
    let mut w = walker_12dof();
    let r = run_schedule(&mut w, &schedule([0.0, 0.0, 0.5]), Mode::Lockstep);
    let reference = &sim2sim()["reference_12dof"]["317_wz"];
    report("12-DoF wz 0.5", &r, reference);
    assert_upright(&r, "12-DoF wz 0.5");
    let want = reference["yaw_at_tcmd"].as_f64().unwrap();
    assert!(
        (r.yaw_change_rad - want).abs() <= 0.1 * want,
        "yaw {:.3} rad vs {:.3} rad",
        r.yaw_change_rad,
        want
    );
}

#[test]
fn the_first_200_policy_observations_match_the_reference_trace() {
    // The trace's policy I/O as CSV (floats printed with 9 significant digits: exact float32); its physics part
    // was recorded with MuJoCo 4.0.1, this is 3.17.0 (same trajectories within 1e-6 m per the study).
    let text = std::fs::read_to_string(policy_dir().join("reference_trace_policy_io.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let obs0 = header.iter().position(|h| *h == "obs0").unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 200);

    let mut w = walker_12dof();
    w.velocity_command = [0.5, 0.0, 0.0];
    let mut k = 0;
    let mut max_err = 0.0f64;
    let mut worst = (0, 0);
    while k < 200 {
        if w.tick() {
            let obs = w.last_observation();
            assert_eq!(obs.len(), 47);
            for (j, &o) in obs.iter().enumerate() {
                let e = (f64::from(o) - rows[k][obs0 + j]).abs();
                if e > max_err {
                    max_err = e;
                    worst = (k, j);
                }
            }
            k += 1;
        }
    }
    println!(
        "max |obs − reference| over 200 steps × 47 terms: {max_err:.2e} at step {}, term {}",
        worst.0, worst.1
    );
    assert!(
        max_err < 1e-3,
        "observation {} of step {} differs by {max_err:.3e}",
        worst.1,
        worst.0
    );
}

fn run_29(cfg: RobotConfig, cmd: [f64; 3]) -> WalkReport {
    let mut w = walker_29dof(cfg);
    run_schedule(&mut w, &schedule(cmd), Mode::Lockstep)
}

#[test]
fn the_29dof_g1_with_armature_and_a_stiff_waist_walks_all_three_commands_near_the_study() {
    let study = sim2sim();
    let reference = &study["improved_setting_waist_kd_x5"]["results"];
    let cfg = RobotConfig::default().with_stiff_waist();
    for (name, cmd) in [
        ("vx", [0.5, 0.0, 0.0]),
        ("vy", [0.0, 0.3, 0.0]),
        ("wz", [0.0, 0.0, 0.5]),
    ] {
        let r = run_29(cfg.clone(), cmd);
        let refr = &reference[format!("nomesh_317_{name}")];
        report(&format!("29-DoF waist kd 15, {name}"), &r, refr);
        assert_upright(&r, name);
        // The study ran this model on this MuJoCo version; the figures agree closely, not bit for bit
        // (f32 commands on the bus, PD as generalised forces instead of motor actuators).
        match name {
            "vx" => {
                let d = r.displacement_m[0].hypot(r.displacement_m[1]);
                let want = refr["dist_cmd"].as_f64().unwrap();
                assert!((d - want).abs() <= 0.15 * want, "{d:.3} vs {want:.3}");
            }
            "vy" => {
                let want = xy(&refr["disp_cmd_xy"])[1];
                assert!(
                    (r.displacement_m[1] - want).abs() <= 0.15 * want,
                    "{:.3} vs {want:.3}",
                    r.displacement_m[1]
                );
            }
            _ => {
                let want = refr["yaw_at_tcmd"].as_f64().unwrap();
                assert!(
                    (r.yaw_change_rad - want).abs() <= 0.15 * want,
                    "{:.3} vs {want:.3}",
                    r.yaw_change_rad
                );
            }
        }
    }
}

#[test]
fn the_29dof_g1_with_the_real_robots_soft_waist_still_walks_forward() {
    let study = sim2sim();
    // deploy_real hold gains (waist kp 300, kd 3) with the required armature.
    let cfg = RobotConfig {
        armature: Armature::JointTable,
        ..RobotConfig::default()
    };
    let r = run_29(cfg, [0.5, 0.0, 0.0]);
    report(
        "29-DoF deploy_real gains, vx",
        &r,
        &study["results_deploy_real_gains"]["nomesh_317_vx"],
    );
    assert!(!r.fell, "fell at {:?}", r.fall_time_s);
    assert!(r.min_pelvis_z_m >= 0.70);
}

#[test]
fn without_armature_the_29dof_pd_is_unstable_as_the_study_found() {
    // The study's control experiment: without joint armature the explicit PD at dt 0.002 is unstable and the
    // robot falls within ~1.3 s. The model's armature is zeroed and the configuration keeps the model's, so
    // this checks that the backend really simulates the armature it is configured with.
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_flat.xml"), robot_29dof());
    let mut model = scene.load().unwrap();
    for a in model.dof_armature_mut().iter_mut() {
        *a = 0.0;
    }
    let cfg = RobotConfig {
        armature: Armature::Model,
        ..RobotConfig::default().with_stiff_waist()
    };
    let plant = MujocoPlant::from_model(model, cfg, PlantOptions::default()).unwrap();
    let mut w = Walker::new(plant, policy()).unwrap();
    let r = run_schedule(
        &mut w,
        &[Segment {
            seconds: 3.0,
            command: [0.5, 0.0, 0.0],
        }],
        Mode::Lockstep,
    );
    assert!(r.fell, "without armature the walk should fail, got {r:?}");
}
