//! Joint-name mapping: the same network exported in Isaac Lab order and in SDK order yields the same
//! SDK-order targets and gains.
mod common;
use kino_policy::{ActionOutput, ObservationInput, Policy, PolicyController, WeightPrecision};
use kino_policy_reference::testpolicy::{JointOrder, KinoTestPolicySpec};

fn spec(order: JointOrder) -> KinoTestPolicySpec {
    KinoTestPolicySpec {
        hidden: vec![64, 32],
        history: 3,
        seed: 11,
        order,
        precision: WeightPrecision::F32,
    }
}

fn varied_input(k: usize) -> ObservationInput {
    let mut i = ObservationInput::default();
    let f = k as f32;
    for j in 0..29 {
        i.q[j] = kino_robot::JOINTS[j].default_q as f32 + 0.1 * (0.37 * f + j as f32).sin();
        i.dq[j] = (0.21 * f + 0.5 * j as f32).cos();
        i.goal.q[j] = 0.2 * (j as f32 * 0.3).sin();
    }
    i.base_lin_vel = [0.3 * (0.1 * f).sin(), 0.1, 0.0];
    i.base_ang_vel = [0.05, -0.02 * f.cos(), 0.1];
    i.root_pos = [0.01 * f, 0.0, 0.78];
    i.object_valid = k.is_multiple_of(2);
    i.object_pos = [0.6, 0.1, 0.4];
    i.goal.has_object = k.is_multiple_of(3);
    i.goal.root_pos = [1.0, 0.5, 0.75];
    i.goal.object_pos = [1.2, 0.4, 0.8];
    i
}

#[test]
fn an_isaac_lab_order_export_produces_the_same_sdk_targets_as_the_sdk_order_export() {
    let dir = common::cache_dir("mapping");
    let isaac = Policy::load(
        spec(JointOrder::IsaacLab)
            .ensure(&dir)
            .expect("generate (run tools/setup)"),
    )
    .expect("load isaac");
    let sdk =
        Policy::load(spec(JointOrder::Sdk).ensure(&dir).expect("generate")).expect("load sdk");
    assert!(
        isaac.contract().untrained,
        "generated policies are flagged untrained"
    );
    assert_eq!(
        isaac.contract().joint_sdk[1],
        6,
        "Isaac position 1 is right_hip_pitch (SDK 6)"
    );
    assert_ne!(isaac.contract().joint_names, sdk.contract().joint_names);
    let (mut a, mut b) = (PolicyController::new(isaac), PolicyController::new(sdk));
    let (mut oa, mut ob) = (ActionOutput::default(), ActionOutput::default());
    let mut differs_from_default = false;
    for k in 0..300 {
        let i = varied_input(k / 10);
        a.step(&i, &mut oa);
        b.step(&i, &mut ob);
        for j in 0..29 {
            assert!(
                (oa.q_target[j] - ob.q_target[j]).abs() <= 1e-5,
                "tick {k} joint {j}: {} vs {}",
                oa.q_target[j],
                ob.q_target[j]
            );
            assert_eq!(
                (oa.kp[j], oa.kd[j]),
                (ob.kp[j], ob.kd[j]),
                "gains of joint {j}"
            );
            differs_from_default |=
                (oa.q_target[j] - kino_robot::JOINTS[j].default_q as f32).abs() > 1e-3;
        }
    }
    assert!(differs_from_default, "the policy moved the targets");
    // Gains land on the right SDK joints: knees (SDK 3, 9) have the 7520-22 servo gains.
    assert!((oa.kp[3] - kino_robot::JOINTS[3].servo_kp as f32).abs() < 1e-4);
}
