//! The safety state machine, driven tick by tick with synthetic time (no DDS, no sleeping).
// Joint loops index several parallel per-joint arrays (command, limits, record) at once.
#![allow(clippy::needless_range_loop)]

use kino_g1_bridge::codec::{LowCmd, LowState, NUM_MOTORS};
use kino_g1_bridge::config::SafetyConfig;
use kino_g1_bridge::remote::{set_buttons, Combo};
use kino_g1_bridge::safety::{is_damping, DampingCause, Decision, Field, JointTargets, Safety};
use kino_robot::{JOINTS, NUM_JOINTS};
use proptest::prelude::*;

const MS: u64 = 1_000_000;

fn state(mode_machine: u8, buttons: u16) -> LowState {
    let mut s = LowState {
        mode_machine,
        tick: 1,
        ..LowState::default()
    };
    set_buttons(&mut s.wireless_remote, buttons);
    s.seal();
    s
}

fn stand(seq: u64, stamp_ns: u64) -> JointTargets {
    let mut t = JointTargets::zeroed();
    t.seq = seq;
    t.stamp_ns = stamp_ns;
    for i in 0..NUM_JOINTS {
        t.q[i] = JOINTS[i].default_q as f32;
        t.kp[i] = JOINTS[i].hold_kp as f32;
        t.kd[i] = JOINTS[i].hold_kd as f32;
    }
    t
}

fn running() -> Safety {
    let mut s = Safety::new(SafetyConfig::default());
    s.on_lowstate(1000 * MS, &state(5, 0));
    s
}

fn bits(names: &[&str]) -> u16 {
    Combo::from_names(names).unwrap().0
}

#[test]
fn nothing_is_sent_before_the_first_lowstate() {
    let mut s = Safety::new(SafetyConfig::default());
    s.on_command(&stand(1, 5 * MS));
    let mut out = LowCmd::default();
    assert_eq!(s.tick(5 * MS, &mut out), Decision::WaitingForState);
    assert_eq!(out, LowCmd::default(), "the output buffer is untouched");
}

#[test]
fn another_robot_is_refused_for_good() {
    let mut s = Safety::new(SafetyConfig::default());
    s.on_lowstate(0, &state(3, 0));
    s.on_lowstate(MS, &state(5, 0));
    s.on_command(&stand(1, MS));
    let mut out = LowCmd::default();
    assert_eq!(
        s.tick(MS, &mut out),
        Decision::Refused {
            mode_machine: 3,
            expected: 5
        }
    );
}

#[test]
fn a_fresh_valid_command_is_forwarded_with_every_motor_field_and_a_valid_crc() {
    let mut s = running();
    let mut cmd = stand(7, 1000 * MS);
    cmd.dq[3] = 0.5;
    cmd.tau[4] = -1.5;
    s.on_command(&cmd);
    let mut out = LowCmd::default();
    assert_eq!(s.tick(1001 * MS, &mut out), Decision::Forward { seq: 7 });
    assert_eq!((out.mode_pr, out.mode_machine), (0, 5));
    for i in 0..NUM_MOTORS {
        let m = &out.motor_cmd[i];
        if i < NUM_JOINTS {
            assert_eq!(
                (m.mode, m.q, m.dq, m.tau, m.kp, m.kd),
                (1, cmd.q[i], cmd.dq[i], cmd.tau[i], cmd.kp[i], cmd.kd[i])
            );
        } else {
            assert_eq!(
                *m,
                Default::default(),
                "motor {i} beyond the 29 joints is disabled"
            );
        }
    }
    assert_eq!(out.reserve, [0; 4], "no trace unless configured");
    assert!(out.check_crc().is_ok());
}

#[test]
fn no_command_yet_means_damping() {
    let mut s = running();
    let mut out = LowCmd::default();
    assert_eq!(
        s.tick(1001 * MS, &mut out),
        Decision::Damping(DampingCause::NoCommand)
    );
    assert!(is_damping(&out, 8.0));
    assert!(out.check_crc().is_ok());
}

#[test]
fn a_silent_control_means_damping_once_its_command_is_older_than_the_limit() {
    let mut s = running();
    s.on_lowstate(1004 * MS, &state(5, 0));
    s.on_command(&stand(1, 1000 * MS));
    let mut out = LowCmd::default();
    assert_eq!(
        s.tick(1006 * MS, &mut out),
        Decision::Forward { seq: 1 },
        "6 ms old: still fresh"
    );
    match s.tick(1006 * MS + 1, &mut out) {
        Decision::Damping(DampingCause::CommandStale { age_ms }) => assert!(age_ms > 6.0),
        d => panic!("{d:?}"),
    }
    assert!(is_damping(&out, 8.0));
    // A new command from a recovered control is forwarded again.
    s.on_command(&stand(2, 1006 * MS));
    assert_eq!(s.tick(1007 * MS, &mut out), Decision::Forward { seq: 2 });
}

#[test]
fn a_stale_lowstate_means_damping_and_a_fresh_one_recovers() {
    let mut s = running();
    s.on_command(&stand(1, 1011 * MS));
    let mut out = LowCmd::default();
    match s.tick(1010 * MS + 1, &mut out) {
        Decision::Damping(DampingCause::LowStateStale { age_ms }) => assert!(age_ms > 10.0),
        d => panic!("{d:?}"),
    }
    assert!(is_damping(&out, 8.0));
    assert_eq!(
        out.mode_machine, 5,
        "damping still carries the robot's mode_machine"
    );
    s.on_lowstate(1012 * MS, &state(5, 0));
    assert_eq!(s.tick(1012 * MS, &mut out), Decision::Forward { seq: 1 });
}

#[test]
fn a_command_outside_any_limit_is_never_forwarded() {
    type Edit = Box<dyn Fn(&mut JointTargets)>;
    let cases: Vec<(usize, Field, Edit)> = vec![
        (
            3,
            Field::Q,
            Box::new(|t| t.q[3] = JOINTS[3].upper as f32 + 0.01),
        ),
        (0, Field::Q, Box::new(|t| t.q[0] = f32::NAN)),
        (5, Field::Kp, Box::new(|t| t.kp[5] = 501.0)),
        (6, Field::Kp, Box::new(|t| t.kp[6] = -1.0)),
        (7, Field::Kd, Box::new(|t| t.kd[7] = 50.5)),
        (
            8,
            Field::Dq,
            Box::new(|t| t.dq[8] = JOINTS[8].velocity as f32 * 1.01),
        ),
        (
            20,
            Field::Tau,
            Box::new(|t| t.tau[20] = -(JOINTS[20].effort as f32) - 0.1),
        ),
        (28, Field::Tau, Box::new(|t| t.tau[28] = f32::INFINITY)),
    ];
    for (joint, field, edit) in cases {
        let mut s = running();
        let mut cmd = stand(9, 1000 * MS);
        edit(&mut cmd);
        s.on_command(&cmd);
        let mut out = LowCmd::default();
        match s.tick(1001 * MS, &mut out) {
            Decision::Damping(DampingCause::CommandRejected {
                joint: j, field: f, ..
            }) => {
                assert_eq!((j, f), (joint, field))
            }
            d => panic!("joint {joint} {field:?}: {d:?}"),
        }
        assert!(is_damping(&out, 8.0));
        assert_eq!(s.counters().commands_rejected, 1);
    }
}

#[test]
fn control_asking_for_damping_gets_the_bridge_damping_command() {
    let mut s = running();
    let mut cmd = stand(3, 1000 * MS);
    cmd.damping = true;
    s.on_command(&cmd);
    let mut out = LowCmd::default();
    assert_eq!(
        s.tick(1001 * MS, &mut out),
        Decision::Damping(DampingCause::Requested)
    );
    assert!(is_damping(&out, 8.0));
}

#[test]
fn the_estop_latches_until_its_buttons_are_released_and_the_release_combination_is_pressed() {
    let mut s = running();
    let mut out = LowCmd::default();
    let mut t = 1000 * MS;
    let mut step = |s: &mut Safety, buttons: u16| {
        t += 2 * MS;
        s.on_lowstate(t, &state(5, buttons));
        s.on_command(&stand(t, t));
        s.tick(t, &mut out)
    };
    assert!(matches!(step(&mut s, 0), Decision::Forward { .. }));
    assert!(
        matches!(step(&mut s, bits(&["L2"])), Decision::Forward { .. }),
        "half the combination does nothing"
    );
    assert_eq!(
        step(&mut s, bits(&["L2", "B"])),
        Decision::Damping(DampingCause::EStop)
    );
    assert_eq!(
        step(&mut s, 0),
        Decision::Damping(DampingCause::EStop),
        "latched after release"
    );
    // The release combination while the e-stop buttons are still held does not count.
    assert_eq!(
        step(&mut s, bits(&["L2", "B", "L1", "start"])),
        Decision::Damping(DampingCause::EStop)
    );
    assert_eq!(
        step(&mut s, bits(&["L1"])),
        Decision::Damping(DampingCause::EStop)
    );
    assert!(matches!(
        step(&mut s, bits(&["L1", "start"])),
        Decision::Forward { .. }
    ));
    assert_eq!(s.counters().estops, 1);
}

#[test]
fn a_robot_changing_its_mode_machine_mid_run_latches_the_estop() {
    let mut s = running();
    s.on_lowstate(1002 * MS, &state(6, 0));
    s.on_command(&stand(1, 1002 * MS));
    let mut out = LowCmd::default();
    assert_eq!(
        s.tick(1002 * MS, &mut out),
        Decision::Damping(DampingCause::EStop)
    );
    assert_eq!(out.mode_machine, 5, "the last trusted identity is kept");
}

#[test]
fn trace_mode_writes_the_lowstate_tick_and_command_seq_into_reserve() {
    let cfg = SafetyConfig {
        trace_in_reserve: true,
        ..SafetyConfig::default()
    };
    let mut s = Safety::new(cfg);
    let mut st = state(5, 0);
    st.tick = 4242;
    st.seal();
    s.on_lowstate(1000 * MS, &st);
    s.on_command(&stand(77, 1000 * MS));
    let mut out = LowCmd::default();
    s.tick(1000 * MS, &mut out);
    assert_eq!(out.reserve, [4242, 77, 0, 0]);
    assert!(out.check_crc().is_ok());
}

proptest! {
    /// Whatever control sends and whenever, what leaves the bridge is either control's command unchanged and within
    /// every limit (exactly when it was within limits and fresh), or the damping command; always with a valid CRC
    /// and the motors beyond 29 disabled.
    #[test]
    fn every_output_is_within_limits_or_damping(
        frac in prop::collection::vec((0.0f32..=1.0, 0.0f32..=1.0, 0.0f32..=1.0, -1.0f32..=1.0, -1.0f32..=1.0), NUM_JOINTS),
        bad in prop::option::of((0usize..NUM_JOINTS, 0usize..5, 1.001f32..3.0)),
        age_ms in 0u64..12,
        state_age_ms in 0u64..14,
    ) {
        let mut s = running();
        let mut cmd = JointTargets::zeroed();
        cmd.seq = 1;
        cmd.stamp_ns = 1000 * MS;
        for (i, (fq, fkp, fkd, ftau, fdq)) in frac.iter().copied().enumerate() {
            let j = &JOINTS[i];
            cmd.q[i] = (j.lower + fq as f64 * (j.upper - j.lower)).clamp(j.lower, j.upper) as f32;
            cmd.kp[i] = fkp * 500.0;
            cmd.kd[i] = fkd * 50.0;
            cmd.tau[i] = ftau * j.effort as f32;
            cmd.dq[i] = fdq * j.velocity as f32;
        }
        if let Some((i, field, k)) = bad {
            let j = &JOINTS[i];
            match field {
                0 => cmd.q[i] = if k > 2.0 { (j.upper + 0.1 * k as f64) as f32 } else { (j.lower - 0.1 * k as f64) as f32 },
                1 => cmd.kp[i] = 500.0 * k,
                2 => cmd.kd[i] = -k,
                3 => cmd.tau[i] = -(j.effort as f32) * k,
                _ => cmd.dq[i] = j.velocity as f32 * k,
            }
        }
        s.on_command(&cmd);
        // The state is refreshed so that its age is state_age_ms at `now`.
        let now = 1000 * MS + age_ms * MS;
        s.on_lowstate(now - state_age_ms.min(age_ms) * MS, &state(5, 0));
        let fresh = age_ms <= 6 && state_age_ms.min(age_ms) <= 10;
        let mut out = LowCmd::default();
        let d = s.tick(now, &mut out);
        prop_assert!(out.check_crc().is_ok());
        for m in &out.motor_cmd[NUM_JOINTS..] {
            prop_assert_eq!(*m, Default::default());
        }
        match d {
            Decision::Forward { .. } => {
                prop_assert!(fresh && bad.is_none(), "forwarded a bad or stale command");
                for i in 0..NUM_JOINTS {
                    let (m, j) = (&out.motor_cmd[i], &JOINTS[i]);
                    prop_assert!(m.mode == 1);
                    prop_assert!(m.q >= j.lower as f32 && m.q <= j.upper as f32);
                    prop_assert!(m.kp >= 0.0 && m.kp <= 500.0 && m.kd >= 0.0 && m.kd <= 50.0);
                    prop_assert!(m.tau.abs() <= j.effort as f32 && m.dq.abs() <= j.velocity as f32);
                    prop_assert_eq!((m.q, m.kp, m.kd, m.tau, m.dq), (cmd.q[i], cmd.kp[i], cmd.kd[i], cmd.tau[i], cmd.dq[i]));
                }
            }
            Decision::Damping(_) => {
                prop_assert!(!(fresh && bad.is_none()), "damped a good, fresh command: {:?}", d);
                prop_assert!(is_damping(&out, 8.0));
            }
            other => prop_assert!(false, "unexpected {:?}", other),
        }
    }
}
