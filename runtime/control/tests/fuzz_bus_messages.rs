//! Bus messages arriving with any bit pattern: robot states, goals, object states and overrides whose every
//! number is an arbitrary bit pattern (NaN, infinities, subnormals, huge values, any mode or id). The control core
//! never panics, never sends a non-finite or out-of-limit target, and refuses what it cannot use (a non-finite goal
//! is counted and not applied; an unusable state makes the loop damp).

use ipc_schemas::{Goal, JointCommand, ObjectState, RobotState, SafetyOverride, NUM_JOINTS};
use kino_control::{ControlConfig, ControlCore};
use proptest::prelude::*;

/// Floats from any bit pattern, a third of them finite and moderate (so the core also runs its normal paths).
fn float() -> impl Strategy<Value = f32> {
    prop_oneof![
        any::<u32>().prop_map(f32::from_bits),
        (-3.0f32..3.0),
        Just(f32::NAN),
        Just(f32::INFINITY),
    ]
}

fn floats<const N: usize>() -> impl Strategy<Value = [f32; N]> {
    proptest::collection::vec(float(), N).prop_map(|v| {
        let mut a = [0.0; N];
        a.copy_from_slice(&v);
        a
    })
}

prop_compose! {
    fn state()(q in floats::<NUM_JOINTS>(), dq in floats::<NUM_JOINTS>(), tau in floats::<NUM_JOINTS>(),
               quat in floats::<4>(), gyro in floats::<3>(), grav in floats::<3>(), root in floats::<3>(),
               rq in floats::<4>(), tq in floats::<4>(), seq in any::<u64>(), stamp in any::<u64>(),
               flags in any::<u32>()) -> RobotState {
        let mut s = RobotState { q, dq, tau, imu_quat: quat, base_ang_vel: gyro, projected_gravity: grav,
            root_pos: root, root_quat: rq, torso_imu_quat: tq, flags, ..Default::default() };
        s.header.seq = seq;
        s.header.stamp_ns = stamp;
        s
    }
}

prop_compose! {
    fn goal()(id in any::<u64>(), root in floats::<3>(), rq in floats::<4>(), q in floats::<NUM_JOINTS>(),
              op in floats::<3>(), oq in floats::<4>(), has in any::<u8>(), idx in any::<u32>(),
              kind in any::<u32>(), dur in float()) -> Goal {
        Goal { goal_id: id, root_pos: root, root_quat: rq, q, object_pos: op, object_quat: oq,
               has_object: has, library_index: idx, kind, duration_s: dur, ..Default::default() }
    }
}

prop_compose! {
    fn object()(pos in floats::<3>(), quat in floats::<4>(), half in floats::<3>(), valid in any::<u8>(),
                attached in any::<u8>()) -> ObjectState {
        ObjectState { pos, quat, half_extents: half, valid, attached, ..Default::default() }
    }
}

prop_compose! {
    fn override_msg()(mode in any::<u32>(), seq in any::<u64>()) -> SafetyOverride {
        let mut o = SafetyOverride { mode, ..Default::default() };
        o.header.seq = seq;
        o
    }
}

fn command_is_safe(c: &JointCommand, core: &ControlCore) -> Result<(), String> {
    if !c.is_finite() {
        return Err(format!("non-finite command {c:?}"));
    }
    let r = core.resolved();
    for j in 0..NUM_JOINTS {
        let (lo, hi) = (r.lower[j], r.upper[j]);
        // Damping commands carry kp = 0 (the target does not matter); any position target stays in limits.
        if c.kp[j] > 0.0 && !(lo - 1e-4..=hi + 1e-4).contains(&c.q[j]) {
            return Err(format!("joint {j} target {} outside [{lo}, {hi}]", c.q[j]));
        }
        if c.tau_ff[j].abs() > r.effort[j] + 1e-3 {
            return Err(format!(
                "joint {j} torque {} beyond {}",
                c.tau_ff[j], r.effort[j]
            ));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn messages_with_any_bit_pattern_never_make_control_send_an_unsafe_command(
        msgs in proptest::collection::vec(
            (proptest::option::of(state()), proptest::option::of(goal()),
             proptest::option::of(object()), proptest::option::of(override_msg())), 1..120),
    ) {
            let cfg = ControlConfig { standup_seconds: 0.1, ..Default::default() };
        let mut core = ControlCore::new(&cfg, None, None).unwrap();
        let mut t = 1_000_000u64;
        for (s, g, o, ov) in &msgs {
            t += 2_000_000;
            let c = *core.tick(t, s.as_ref(), g.as_ref(), o.as_ref(), ov.as_ref());
            if let Err(e) = command_is_safe(&c, &core) {
                return Err(TestCaseError::fail(e));
            }
        }
    }
}

#[test]
fn a_goal_with_a_nan_is_counted_and_never_applied() {
    let cfg = ControlConfig {
        standup_seconds: 0.1,
        ..Default::default()
    };
    let mut core = ControlCore::new(&cfg, None, None).unwrap();
    let mut g = Goal {
        goal_id: 7,
        root_quat: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    g.q[3] = f32::NAN;
    core.tick(1, None, Some(&g), None, None);
    assert_eq!(core.rejected_goals(), 1);
    assert!(core.current_goal().is_none());
}
