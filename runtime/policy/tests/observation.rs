//! The observation builder and controller against the walking policy's reference trace: observations rebuilt
//! from the stored MuJoCo state (≤ 1e-6), and the whole controller (decimation, LSTM, action mapping, held
//! joints) reproducing the trace's targets.
mod common;
use kino_policy::contract::PolicyContract;
use kino_policy::{
    projected_gravity, ActionOutput, LoadOptions, ObservationBuilder, ObservationInput, Policy,
    PolicyController, SafetyStatus,
};

fn walking_contract_path() -> std::path::PathBuf {
    std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../weights/unitree_g1_walking.json"
    ))
}

struct Trace {
    obs: Vec<f32>,
    action: Vec<f32>,
    target: Vec<f32>,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    cmd: Vec<f64>,
    t: Vec<f64>,
}

fn trace() -> Trace {
    let npz = common::walking_dir().join("reference_trace.npz");
    Trace {
        obs: common::npz_f32(&npz, "obs").1,
        action: common::npz_f32(&npz, "action").1,
        target: common::npz_f32(&npz, "target_q").1,
        qpos: common::npz_array(&npz, "qpos").1,
        qvel: common::npz_array(&npz, "qvel").1,
        cmd: common::npz_array(&npz, "cmd").1,
        t: common::npz_array(&npz, "t").1,
    }
}

/// The robot state of trace step k as the control loop would hold it (12 leg joints, the rest at 0).
fn input_at(tr: &Trace, k: usize) -> ObservationInput {
    let qp = &tr.qpos[k * 19..(k + 1) * 19];
    let qv = &tr.qvel[k * 18..(k + 1) * 18];
    let mut i = ObservationInput::default();
    let quat = [qp[3] as f32, qp[4] as f32, qp[5] as f32, qp[6] as f32];
    i.imu_quat = quat;
    i.root_quat = quat;
    i.root_pos = [qp[0] as f32, qp[1] as f32, qp[2] as f32];
    i.projected_gravity = projected_gravity(quat);
    i.base_ang_vel = [qv[3] as f32, qv[4] as f32, qv[5] as f32];
    for j in 0..12 {
        i.q[j] = qp[7 + j] as f32;
        i.dq[j] = qv[6 + j] as f32;
    }
    i.velocity_command = [
        tr.cmd[k * 3] as f32,
        tr.cmd[k * 3 + 1] as f32,
        tr.cmd[k * 3 + 2] as f32,
    ];
    i.time_s = tr.t[k];
    i
}

#[test]
fn the_builder_reproduces_the_47_walking_observations_from_the_mujoco_state_within_1e6() {
    let tr = trace();
    let c = PolicyContract::from_file(&walking_contract_path()).expect("walking contract");
    assert_eq!(c.obs_dim(), 47);
    let mut b = ObservationBuilder::new(&c);
    let mut out = vec![0.0f32; 47];
    let mut worst = (0.0f32, 0, 0);
    for k in 0..200 {
        let last: Vec<f32> = if k == 0 {
            vec![0.0; 12]
        } else {
            tr.action[(k - 1) * 12..k * 12].to_vec()
        };
        b.build(&input_at(&tr, k), &last, &mut out);
        for (e, (a, r)) in out.iter().zip(&tr.obs[k * 47..(k + 1) * 47]).enumerate() {
            if (a - r).abs() > worst.0 {
                worst = ((a - r).abs(), k, e);
            }
        }
    }
    assert!(
        worst.0 <= 1e-6,
        "max error {} at step {} element {}",
        worst.0,
        worst.1,
        worst.2
    );
}

#[test]
fn the_controller_runs_the_walking_policy_every_tenth_tick_and_reproduces_the_trace_targets() {
    let tr = trace();
    let onnx = common::walking_dir().join("g1_motion_lstm.onnx");
    let p = Policy::load_with_contract(&onnx, walking_contract_path(), LoadOptions::default())
        .expect("load walking policy");
    let mut ctl = PolicyController::new(p);
    let mut out = ActionOutput::default();
    let (mut worst_t, mut worst_o) = (0.0f32, 0.0f32);
    for k in 0..200 {
        // Ticks 10k+1 .. 10k+9 see intermediate states the trace does not store; the policy must not run there.
        let state = input_at(&tr, k);
        for tick in 1..=10 {
            let ran = ctl.step(&state, &mut out);
            assert_eq!(ran, tick == 10, "policy ran on tick {tick} of period {k}");
            if k == 0 && tick < 10 {
                for j in 0..12 {
                    assert_eq!(
                        out.q_target[j],
                        ctl.policy().contract().default_q[j],
                        "default pose before the first policy step"
                    );
                }
            }
        }
        for (a, r) in ctl
            .last_observation()
            .iter()
            .zip(&tr.obs[k * 47..(k + 1) * 47])
        {
            worst_o = worst_o.max((a - r).abs());
        }
        // The safety layer clamps targets to the joint limits (the trace exceeds left ankle roll by 4.5e-4 rad
        // once); otherwise the targets are the reference's.
        let mut beyond = 0u8;
        for j in 0..12 {
            let (lo, hi) = (
                kino_robot::JOINTS[j].lower as f32,
                kino_robot::JOINTS[j].upper as f32,
            );
            let r = tr.target[k * 12 + j];
            beyond += u8::from(r < lo || r > hi);
            worst_t = worst_t.max((out.q_target[j] - r.clamp(lo, hi)).abs());
        }
        let expected = if beyond == 0 {
            SafetyStatus::Ok
        } else {
            SafetyStatus::Clamped(beyond)
        };
        // Waist and arms are held at 0 with the deploy_real gains.
        assert_eq!(
            (out.q_target[12], out.kp[12], out.kd[12]),
            (0.0, 300.0, 3.0)
        );
        assert_eq!((out.q_target[18], out.kp[18], out.kd[18]), (0.0, 50.0, 2.0));
        assert_eq!((out.kp[3], out.kd[3]), (150.0, 4.0));
        assert_eq!(out.status, expected, "policy step {k}");
    }
    assert!(worst_o <= 1e-5, "observation error {worst_o}");
    assert!(worst_t <= 1e-5, "target error {worst_t}");
    assert_eq!(ctl.policy_steps(), 200);
}

#[test]
fn reset_clears_recurrent_state_so_a_rerun_gives_identical_actions() {
    let tr = trace();
    let onnx = common::walking_dir().join("g1_motion_lstm_cell.onnx");
    let p =
        Policy::load_with_contract(&onnx, walking_contract_path(), LoadOptions::default()).unwrap();
    let mut ctl = PolicyController::new(p);
    let mut out = ActionOutput::default();
    let mut first = Vec::new();
    for round in 0..2 {
        ctl.reset();
        for k in 0..20 {
            for _ in 0..10 {
                ctl.step(&input_at(&tr, k), &mut out);
            }
            if round == 0 {
                first.push(ctl.last_action().to_vec());
            } else {
                assert_eq!(ctl.last_action(), &first[k][..], "step {k} after reset");
            }
        }
    }
    assert!(
        ctl.policy().state(0).iter().any(|&h| h != 0.0),
        "state is carried between steps"
    );
}

#[test]
fn world_frame_goals_and_objects_are_expressed_in_the_current_base_frame() {
    use kino_policy::obs::{to_base_pos, to_base_quat};
    // Base at (1, 2, 0.8) yawed +90°: a world point 1 m further along world +y lies 1 m ahead (+x) of the base.
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let yaw90 = [s, 0.0, 0.0, s];
    let p = to_base_pos([1.0, 2.0, 0.8], yaw90, [1.0, 3.0, 0.8]);
    assert!(
        (p[0] - 1.0).abs() < 1e-6 && p[1].abs() < 1e-6 && p[2].abs() < 1e-6,
        "{p:?}"
    );
    // A goal with the base's own orientation is the identity; the sign is canonical (w ≥ 0).
    let q = to_base_quat(yaw90, [-s, 0.0, 0.0, -s]);
    assert!(
        (q[0] - 1.0).abs() < 1e-6 && q[1..].iter().all(|v| v.abs() < 1e-6),
        "{q:?}"
    );
}
