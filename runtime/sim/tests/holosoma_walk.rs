//! The holosoma-inference 0.1.3 G1 29-DoF locomotion policies (FastSAC and PPO, contract
//! `weights/holosoma_g1_29dof_loco.json`) walking the 29-DoF G1 in MuJoCo through the runtime, lockstep:
//! `g1_mjlab_nomesh.xml` in the flat scene with the model's position actuators off and the metadata's kp/kd
//! applied as PD by the backend every 2 ms, the policy at 50 Hz. Issue 15 quotes, for the same model and MuJoCo
//! 3.17 (a separate Python loop), vx 0.5 m/s for 10 s then stop 5 s: fastsac 3.98 m, ppo 3.66 m, tilt ≤ 3.4°,
//! pelvis ≥ 0.737 m, ≤ 0.14 m drift after the stop.
// The MuJoCo crate's test helpers (paths to the scenes and policies in ../shared) serve these tests too.
#[path = "../../sim_mujoco/tests/common/mod.rs"]
mod common;
use common::*;
use kino_policy::holosoma::{contract_path, HolosomaLoco};
use kino_policy::{LoadOptions, Policy};
use kino_sim::walk::{run_schedule, Segment, WalkReport, Walker};
use kino_sim_mujoco::{scenes_dir, Mode, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};

fn walker(v: HolosomaLoco) -> Walker {
    let policy = Policy::load_with_contract(
        kino_policy_reference::holosoma::onnx(v)
            .expect("holosoma-inference installed by tools/setup"),
        contract_path(),
        LoadOptions::default(),
    )
    .unwrap();
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_flat.xml"), robot_29dof());
    // The scene's 29-DoF robot configuration (armature from the joint table); every joint is driven by the
    // policy, so its hold gains do not apply.
    let cfg = RobotConfig::from_file(&scenes_dir().join("g1_29dof.toml")).unwrap();
    let plant = MujocoPlant::load(&scene, cfg, PlantOptions::default()).unwrap();
    Walker::new(plant, policy).unwrap()
}

fn print(what: &str, r: &WalkReport) {
    println!(
        "{what}: moved ({:+.3}, {:+.3}) m = {:.3} m in the first segment, yaw {:+.3} rad, tilt ≤ {:.2}°, \
         pelvis ≥ {:.3} m, {:.3} m after it, fell {}, {:.0}× real time",
        r.displacement_m[0],
        r.displacement_m[1],
        r.displacement_m[0].hypot(r.displacement_m[1]),
        r.yaw_change_rad,
        r.max_tilt_deg,
        r.min_pelvis_z_m,
        r.stop_drift_m,
        r.fell,
        r.realtime_factor
    );
}

#[test]
fn both_variants_walk_forward_at_half_a_metre_per_second_and_stop_upright() {
    for (v, quoted) in [(HolosomaLoco::FastSac, 3.98), (HolosomaLoco::Ppo, 3.66)] {
        let mut w = walker(v);
        let r = run_schedule(
            &mut w,
            &[
                Segment {
                    seconds: 10.0,
                    command: [0.5, 0.0, 0.0],
                },
                Segment {
                    seconds: 5.0,
                    command: [0.0; 3],
                },
            ],
            Mode::Lockstep,
        );
        print(&format!("{} vx 0.5 10 s + stop 5 s", v.name()), &r);
        let what = v.name();
        assert!(!r.fell, "{what}: fell at {:?}", r.fall_time_s);
        assert_eq!(r.policy_steps, 750, "{what}: 50 Hz for 15 s");
        let d = r.displacement_m[0].hypot(r.displacement_m[1]);
        assert!(
            (d - quoted).abs() <= 0.15 * quoted,
            "{what}: walked {d:.3} m in 10 s, issue 15 quotes {quoted} m"
        );
        assert!(
            r.displacement_m[0] >= 0.9 * d,
            "{what}: mostly forward {:?}",
            r.displacement_m
        );
        assert!(r.max_tilt_deg <= 6.0, "{what}: tilt {:.2}°", r.max_tilt_deg);
        assert!(
            r.min_pelvis_z_m >= 0.70,
            "{what}: pelvis {:.3} m",
            r.min_pelvis_z_m
        );
        assert!(
            r.stop_drift_m <= 0.25,
            "{what}: {:.3} m after the stop",
            r.stop_drift_m
        );
        assert_eq!(
            r.non_foot_contact_steps, 0,
            "{what}: only the feet touch the floor"
        );
    }
}

#[test]
fn at_zero_command_both_variants_stand_still() {
    for v in HolosomaLoco::ALL {
        let mut w = walker(v);
        // Settle from the model's initial pose, then measure 5 s of standing.
        let settle = run_schedule(
            &mut w,
            &[Segment {
                seconds: 2.0,
                command: [0.0; 3],
            }],
            Mode::Lockstep,
        );
        assert!(!settle.fell, "{}: fell while settling", v.name());
        let r = run_schedule(
            &mut w,
            &[Segment {
                seconds: 5.0,
                command: [0.0; 3],
            }],
            Mode::Lockstep,
        );
        print(&format!("{} zero command 5 s (after 2 s)", v.name()), &r);
        let dq_max = w.state().dq.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        println!("{}: max |dq| at the end {dq_max:.4} rad/s", v.name());
        let d = r.displacement_m[0].hypot(r.displacement_m[1]);
        assert!(!r.fell && r.max_tilt_deg <= 5.0, "{}: {r:?}", v.name());
        // Standing still, not stepping in place: the pelvis stays put and the joints come to rest.
        assert!(d <= 0.03, "{}: pelvis moved {d:.4} m standing", v.name());
        assert!(
            r.yaw_change_rad.abs() <= 0.15,
            "{}: yaw {:.4}",
            v.name(),
            r.yaw_change_rad
        );
        assert!(
            dq_max <= 0.2,
            "{}: joints still moving, max |dq| {dq_max}",
            v.name()
        );
    }
}
