//! IK recovers random reachable configurations, respects joint limits, and refuses what it cannot reach.
// The robot crate's test helpers (paths to ../shared and the venv, a seeded RNG) serve these tests too.
#[path = "../../../runtime/robot/tests/common/mod.rs"]
mod common;
use common::Rng;
use kino_retarget::glam::{DQuat, DVec3};
use kino_retarget::{IkError, IkOptions, IkSolver, Method, Task};
use kino_robot::{default_pose, G1Frames, Model};

/// A random valid configuration: joints uniform inside their limits (shrunk by `margin` of the range), root at
/// the origin at standing height with a random heading.
fn random_config(model: &Model, rng: &mut Rng, margin: f64) -> Vec<f64> {
    let mut q = model.qpos_zero();
    q[2] = 0.75;
    let r = DQuat::from_rotation_z(rng.uniform(-3.1, 3.1));
    q[3..7].copy_from_slice(&[r.w, r.x, r.y, r.z]);
    for j in &model.joints {
        let m = (j.upper - j.lower) * margin;
        q[j.qpos] = rng.uniform(j.lower + m, j.upper - m);
    }
    q
}

/// Position targets of hands, feet and pelvis made by FK of `q`.
fn targets(model: &Model, q: &[f64]) -> Vec<Task> {
    let f = G1Frames::new(model).unwrap();
    let mut kin = model.kinematics();
    model.forward(q, &mut kin);
    [
        ("left_foot", f.left_foot),
        ("right_foot", f.right_foot),
        ("left_palm", f.left_palm),
        ("right_palm", f.right_palm),
        ("pelvis", f.pelvis),
    ]
    .into_iter()
    .map(|(n, fr)| Task::position(n, fr, model.frame_pose(&kin, fr).0, DVec3::ONE, Some(1e-3)))
    .collect()
}

fn start(model: &Model, target: &[f64]) -> Vec<f64> {
    let mut q = target[..7].to_vec();
    q.extend_from_slice(&default_pose());
    debug_assert_eq!(q.len(), model.nq());
    q
}

fn convergence_rate(method: Method, n: usize, margin: f64) -> (usize, usize) {
    let model = Model::g1();
    let mut solver = IkSolver::new(model.clone());
    let opts = IkOptions {
        method,
        max_iter: 200,
        ..IkOptions::default()
    };
    let mut rng = Rng::seeded(2024);
    let mut ok = 0;
    for _ in 0..n {
        let truth = random_config(&model, &mut rng, margin);
        let tasks = targets(&model, &truth);
        let mut q = start(&model, &truth);
        match solver.solve(&mut q, &tasks, None, &opts) {
            Ok(r) => {
                assert!(
                    r.converged && r.residuals.iter().all(|t| t.error <= 1e-3),
                    "{r:?}"
                );
                ok += 1;
            }
            Err(IkError::Unreachable { .. }) => {}
            Err(e) => panic!("{e}"),
        }
        if method == Method::Qp {
            for j in &model.joints {
                assert!(
                    q[j.qpos] >= j.lower && q[j.qpos] <= j.upper,
                    "{} = {} outside [{}, {}]",
                    j.name,
                    q[j.qpos],
                    j.lower,
                    j.upper
                );
            }
        }
    }
    (ok, n)
}

#[test]
fn dls_recovers_at_least_99_percent_of_random_reachable_configurations_within_1_mm() {
    let (ok, n) = convergence_rate(Method::Dls, 300, 0.0);
    assert!(ok * 100 >= n * 99, "DLS converged on {ok}/{n}");
}

#[test]
fn qp_recovers_at_least_99_percent_of_random_reachable_configurations_within_1_mm_inside_the_limits(
) {
    let (ok, n) = convergence_rate(Method::Qp, 300, 0.0);
    assert!(ok * 100 >= n * 99, "QP converged on {ok}/{n}");
}

#[test]
fn qp_reaches_targets_made_with_joints_at_their_limits_without_leaving_them() {
    let model = Model::g1();
    let mut solver = IkSolver::new(model.clone());
    let opts = IkOptions {
        method: Method::Qp,
        max_iter: 300,
        ..IkOptions::default()
    };
    let mut rng = Rng::seeded(77);
    let (mut ok, n) = (0, 100);
    for _ in 0..n {
        let mut truth = random_config(&model, &mut rng, 0.0);
        // Put knees and elbows exactly on a limit: the targets then lie on the boundary of the reachable set.
        for name in [
            "left_knee_joint",
            "right_knee_joint",
            "left_elbow_joint",
            "right_elbow_joint",
        ] {
            let j = &model.joints[model.joint(name).unwrap()];
            truth[j.qpos] = if rng.uniform(0.0, 1.0) < 0.5 {
                j.lower
            } else {
                j.upper
            };
        }
        let tasks = targets(&model, &truth);
        let mut q = start(&model, &truth);
        if solver.solve(&mut q, &tasks, None, &opts).is_ok() {
            ok += 1;
        }
        for j in &model.joints {
            assert!(
                q[j.qpos] >= j.lower && q[j.qpos] <= j.upper,
                "{} left its limits",
                j.name
            );
        }
    }
    assert!(
        ok * 100 >= n * 95,
        "QP converged on {ok}/{n} boundary targets"
    );
}

#[test]
fn a_target_out_of_reach_is_refused_with_the_residual_of_each_task() {
    let model = Model::g1();
    let f = G1Frames::new(&model).unwrap();
    let mut solver = IkSolver::new(model.clone());
    let mut q = model.qpos_zero();
    q[2] = 0.76;
    q[7..].copy_from_slice(&default_pose());
    let tasks = vec![
        Task::position(
            "left_foot",
            f.left_foot,
            DVec3::new(0.0, 0.12, 0.0),
            DVec3::ONE,
            Some(1e-3),
        ),
        Task::position(
            "left_palm",
            f.left_palm,
            DVec3::new(0.0, 3.0, 0.5),
            DVec3::ONE,
            Some(1e-3),
        ),
    ];
    for method in [Method::Dls, Method::Qp] {
        let opts = IkOptions {
            method,
            max_iter: 100,
            restarts: 2,
            ..IkOptions::default()
        };
        let mut qq = q.clone();
        match solver.solve(&mut qq, &tasks, None, &opts) {
            Err(IkError::Unreachable {
                iterations,
                residuals,
            }) => {
                // Every attempt (the first and two restarts) ran to the iteration limit.
                assert_eq!(iterations, 300);
                let palm = residuals.iter().find(|r| r.name == "left_palm").unwrap();
                assert!(palm.error > 0.3, "{palm:?}");
                let msg = IkError::Unreachable {
                    iterations,
                    residuals: residuals.clone(),
                }
                .to_string();
                assert!(msg.contains("left_palm"), "{msg}");
            }
            other => panic!("{method:?}: expected Unreachable, got {other:?}"),
        }
    }
}

#[test]
fn non_finite_targets_and_configurations_are_refused() {
    let model = Model::g1();
    let f = G1Frames::new(&model).unwrap();
    let mut solver = IkSolver::new(model.clone());
    let mut q = model.qpos_zero();
    let bad = vec![Task::position(
        "left_palm",
        f.left_palm,
        DVec3::new(f64::NAN, 0.0, 0.0),
        DVec3::ONE,
        Some(1e-3),
    )];
    assert!(matches!(
        solver.solve(&mut q, &bad, None, &IkOptions::default()),
        Err(IkError::NonFinite(_))
    ));
    q[9] = f64::INFINITY;
    assert!(matches!(
        solver.solve(&mut q, &[], None, &IkOptions::default()),
        Err(IkError::NonFinite(_))
    ));
    let mut short = vec![0.0; 10];
    assert!(matches!(
        solver.solve(&mut short, &[], None, &IkOptions::default()),
        Err(IkError::Length { .. })
    ));
}
