//! `kino bench sim`: both robots with the policy in the loop, lockstep (moved from kino_sim_mujoco's walk tests).
// The MuJoCo crate's test helpers (paths to ../shared) serve this test too.
#[path = "../../runtime/sim_mujoco/tests/common/mod.rs"]
mod common;
use common::*;
use kino_sim_mujoco::{scenes_dir, RobotConfig, SceneSpec};

#[test]
fn the_benchmark_measures_both_robots_with_the_policy_in_the_loop() {
    use kino_benchmarks::sim::{run, BenchCase, BenchConfig};
    let cfg = BenchConfig {
        cases: vec![
            BenchCase {
                name: "g1_12dof".into(),
                scene: SceneSpec::file(scene_12dof()),
                robot: RobotConfig::default(),
            },
            BenchCase {
                name: "g1_29dof".into(),
                scene: SceneSpec::with_robot(scenes_dir().join("g1_flat.xml"), robot_29dof()),
                robot: RobotConfig::default().with_stiff_waist(),
            },
        ],
        policy: policy_dir().join("g1_motion_lstm.onnx"),
        meta: concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../weights/unitree_g1_walking.json"
        )
        .into(),
        seconds: 0.5,
    };
    let r = run(&cfg).unwrap();
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    assert_eq!(r.mujoco, "3.17.0");
    assert_eq!(r.results.len(), 2);
    for c in &r.results {
        assert_eq!(c.steps, 250, "{}", c.name);
        assert_eq!(c.policy_steps, 25, "{}", c.name);
        assert!(
            c.steps_per_s > 0.0 && c.physics_only_steps_per_s > 0.0 && !c.fell,
            "{c:?}"
        );
        assert!(
            (c.realtime_factor - c.steps_per_s * 0.002).abs() < 1e-6 * c.realtime_factor.max(1.0)
        );
    }
    assert_eq!((r.results[0].nq, r.results[1].nq), (19, 36));
}
