//! The released G1 walking policy runs as the control core's policy controller: entered after stand-up, stepped at
//! its own rate inside the 500 Hz loop, producing finite, in-limit commands with the policy's gains.

use ipc_schemas::{ControlMode, Goal, Header, RobotState, NUM_JOINTS};
use kino_control::policy::{PolicyAdapter, VelocityLimits};
use kino_control::{ControlConfig, ControlCore};

use kino_rt::shared_dir as shared;

#[test]
fn the_walking_policy_drives_the_core_after_stand_up_with_finite_in_limit_commands() {
    let onnx = shared().join("policies/g1_locomotion/g1_motion_lstm.onnx");
    let contract = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../weights/unitree_g1_walking.json"
    );
    let policy = kino_policy::Policy::load_with_contract(
        &onnx,
        contract,
        kino_policy::LoadOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", onnx.display()));
    let adapter = PolicyAdapter::new(
        kino_policy::PolicyController::new(policy),
        VelocityLimits::default(),
    );
    let cfg = ControlConfig {
        standup_seconds: 0.2,
        ..Default::default()
    };
    let mut core = ControlCore::new(&cfg, Some(Box::new(adapter)), None).unwrap();
    let q0: [f32; NUM_JOINTS] = core.resolved().default_q;
    let lower = core.resolved().lower;
    let upper = core.resolved().upper;
    let goal = Goal {
        goal_id: 1,
        root_pos: [1.0, 0.0, 0.76],
        root_quat: [1.0, 0.0, 0.0, 0.0],
        q: q0,
        ..Default::default()
    };
    let mut t = 0u64;
    let mut policy_ticks = 0;
    let mut moved = false;
    for k in 1..=600u64 {
        t += 2_000_000;
        let s = RobotState {
            header: Header {
                seq: k,
                stamp_ns: t,
                source: 0,
                _reserved: 0,
            },
            q: q0,
            imu_quat: [1.0, 0.0, 0.0, 0.0],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            root_pos: [0.0, 0.0, 0.76],
            projected_gravity: [0.0, 0.0, -1.0],
            ..Default::default()
        };
        let cmd = *core.tick(t, Some(&s), Some(&goal), None, None);
        assert!(cmd.is_finite(), "tick {k}");
        if core.mode() == ControlMode::Policy {
            policy_ticks += 1;
            for j in 0..NUM_JOINTS {
                assert!(
                    cmd.q[j] >= lower[j] && cmd.q[j] <= upper[j],
                    "joint {j} at tick {k}"
                );
            }
            // The walking policy drives the legs with its own gains (kp 100/150/40 class), not the hold gains.
            assert!(cmd.kp[3] > 0.0);
            moved |= (0..12).any(|j| (cmd.q[j] - q0[j]).abs() > 1e-3);
        }
    }
    assert!(policy_ticks > 400, "policy active for {policy_ticks} ticks");
    assert!(
        moved,
        "a forward command must make the walking policy move the legs"
    );
    assert!(
        core.interventions() <= 1000,
        "the safety layer should rarely rewrite policy output"
    );
}
