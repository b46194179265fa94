//! The ankle strategy sideways: a measured centre of mass to one side of its target gets an ankle roll torque that
//! pushes the body back, bounded by what a foot holds before it tips onto its edge. The measured state is the
//! reference's, moved sideways as a whole (no joint changes, so nothing else in the command changes with it).

use kino_robot::Model;
use kino_wbc::controller::WbcGoal;
use kino_wbc::{KeyframeController, WbcConfig, WbcInput};

const ANKLE_ROLL: [usize; 2] = [5, 11];

/// The ankle roll torques after 300 ticks standing with the measured base held `dy` m to the left of the
/// reference (the centre-of-mass velocity estimate has settled to zero by then).
fn ankle_roll_torque(dy: f64) -> [f64; 2] {
    let mut wbc = KeyframeController::new(Model::g1(), WbcConfig::default()).unwrap();
    let mut qpos = [0.0; 36];
    qpos[2] = 0.76;
    qpos[3] = 1.0;
    qpos[7..].copy_from_slice(&kino_robot::default_pose());
    wbc.enter(&qpos, None);
    let stand = WbcGoal {
        id: 1,
        root_pos: glam::DVec3::new(0.0, 0.0, 0.76),
        q: kino_robot::default_pose(),
        object_pos: glam::DVec3::ZERO,
        has_object: false,
        duration_s: 1.0,
    };
    let dq = [0.0; 29];
    // Settle standing in a kinematic closed loop, then hold the measured base aside.
    for _ in 0..1500 {
        wbc.tick(&WbcInput {
            qpos: &qpos,
            dq: &dq,
            goal: Some(&stand),
            object: None,
            dt: 0.002,
        });
        qpos = *wbc.reference();
    }
    let mut measured = qpos;
    measured[1] += dy;
    let mut tau = [0.0; 2];
    for _ in 0..300 {
        let cmd = wbc.tick(&WbcInput {
            qpos: &measured,
            dq: &dq,
            goal: Some(&stand),
            object: None,
            dt: 0.002,
        });
        tau = ANKLE_ROLL.map(|j| cmd.tau[j]);
    }
    tau
}

#[test]
fn a_centre_of_mass_to_the_left_gets_a_roll_torque_that_pushes_the_body_right_and_to_the_right_the_opposite(
) {
    let cfg = WbcConfig::default();
    let centred = ankle_roll_torque(0.0);
    let left = ankle_roll_torque(0.02);
    let right = ankle_roll_torque(-0.02);
    // Each ankle: half of kp × 2 cm, negative to the left (a negative roll torque pushes the body right).
    let expect = 0.5 * cfg.ankle_roll_kp * 0.02;
    for i in 0..2 {
        let (l, r) = (left[i] - centred[i], right[i] - centred[i]);
        assert!(
            (l + expect).abs() < 0.05 * expect,
            "ankle {i}: {l:.2} N·m for 2 cm left (expected −{expect:.2})"
        );
        assert!(
            (r - expect).abs() < 0.05 * expect,
            "ankle {i}: {r:.2} N·m for 2 cm right (expected +{expect:.2})"
        );
    }
}

#[test]
fn the_sideways_roll_torque_is_bounded_by_what_a_foot_holds_before_tipping() {
    let cfg = WbcConfig::default();
    let centred = ankle_roll_torque(0.0);
    let far = ankle_roll_torque(0.15);
    for i in 0..2 {
        let d = far[i] - centred[i];
        assert!(
            d < -0.8 * cfg.ankle_roll_max_nm && d >= -cfg.ankle_roll_max_nm - 1e-9,
            "ankle {i}: {d:.2} N·m for 15 cm (bound {} N·m)",
            cfg.ankle_roll_max_nm
        );
    }
}
