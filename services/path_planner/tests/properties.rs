//! Properties of whole plans (arc or Dubins, dense samples, greedy goals) on random inputs.

use core::f64::consts::PI;
use kino_path_planner::planner::SELECT_EPS;
use kino_path_planner::{angle_diff, Limits, PathKind, PlanError, Planner, Pose2, Rigid2, Sample};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

fn pose() -> impl Strategy<Value = Pose2> {
    (-5.0..5.0f64, -5.0..5.0f64, -4.0..4.0f64).prop_map(|(x, y, yaw)| Pose2::new(x, y, yaw))
}

/// Limits from their parameters, always consistent: the arc tolerance at most half the heading limit
/// and the step shortened so that one step's turn fits in the rest.
fn make_limits(k: f64, step: f64, head_deg: f64, disp: f64, tol_frac: f64) -> Limits {
    let head = head_deg.to_radians();
    let tol = (tol_frac * head / 2.0).min(15f64.to_radians());
    Limits {
        max_curvature: k,
        sample_step_m: step.min(0.9 * (head - tol) / k),
        max_heading_change_rad: head,
        max_displacement_m: disp,
        arc_heading_tol_rad: tol,
    }
}

fn limits() -> impl Strategy<Value = Limits> {
    (
        0.5..10.0f64,
        0.005..0.05f64,
        30.0..60.0f64,
        1.0..3.0f64,
        0.0..1.0f64,
    )
        .prop_map(|(k, step, head, disp, tol)| make_limits(k, step, head, disp, tol))
}

fn within_rules(a: &Sample, b: &Sample, l: &Limits) -> bool {
    b.turn - a.turn <= l.max_heading_change_rad + SELECT_EPS
        && a.pose.distance(&b.pose) <= l.max_displacement_m + SELECT_EPS
}

/// Plans, or skips the case when the plan needs more goals than fit (rare: see the last test); any
/// other refusal fails the test.
fn planned(l: Limits, a: &Pose2, b: &Pose2) -> Option<(kino_path_planner::Plan, Vec<Sample>)> {
    let mut p = Planner::new(l).expect("generated limits are consistent");
    match p.plan(a, b) {
        Ok(plan) => Some((plan, p.samples().to_vec())),
        Err(PlanError::TooManyGoals { .. }) => None,
        Err(e) => panic!("{a:?} -> {b:?} with {l:?}: {e}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn plans_start_at_the_start_end_at_the_target_and_are_no_shorter_than_the_chord(l in limits(), a in pose(), b in pose()) {
        let Some((plan, samples)) = planned(l, &a, &b) else { return Ok(()) };
        prop_assert_eq!(samples[0].pose, a);
        prop_assert_eq!(*plan.goals.as_slice().last().unwrap(), b);
        let end = plan.path.endpoint();
        prop_assert!(end.distance(&b) < 1e-9, "path ends at {:?}, goal {:?}", end, b);
        let tol = match plan.path.kind { PathKind::Arc => l.arc_heading_tol_rad, PathKind::Dubins(_) => 0.0 };
        prop_assert!(angle_diff(end.yaw, b.yaw).abs() <= tol + 1e-9);
        prop_assert!(plan.path.length() >= a.distance(&b) - 1e-12);
    }

    #[test]
    fn plans_are_invariant_under_rigid_motions_of_both_poses(
        l in limits(), a in pose(), b in pose(), angle in -PI..PI, tx in -10.0..10.0f64, ty in -10.0..10.0f64,
    ) {
        let Some((p, _)) = planned(l, &a, &b) else { return Ok(()) };
        let t = Rigid2 { angle, tx, ty };
        let Some((q, _)) = planned(l, &t.apply(&a), &t.apply(&b)) else {
            return Err(TestCaseError::fail("the moved problem was refused"));
        };
        prop_assert_eq!(p.path.kind, q.path.kind);
        for (s, u) in p.path.segments().iter().zip(q.path.segments()) {
            prop_assert!((s.length - u.length).abs() < 1e-7 && (s.curvature - u.curvature).abs() < 1e-7);
        }
        prop_assert_eq!(p.goals.sample_indices(), q.goals.sample_indices());
        for (g, h) in p.goals.as_slice().iter().zip(q.goals.as_slice()) {
            let m = t.apply(g);
            prop_assert!(m.distance(h) < 1e-7 && angle_diff(m.yaw, h.yaw).abs() < 1e-7, "{:?} vs {:?}", m, h);
        }
    }

    #[test]
    fn mirroring_both_poses_swaps_left_and_right(l in limits(), a in pose(), b in pose()) {
        let mirror = |p: &Pose2| Pose2::new(p.x, -p.y, -p.yaw);
        let Some((p, _)) = planned(l, &a, &b) else { return Ok(()) };
        let Some((q, _)) = planned(l, &mirror(&a), &mirror(&b)) else {
            return Err(TestCaseError::fail("the mirrored problem was refused"));
        };
        match (p.path.kind, q.path.kind) {
            (PathKind::Arc, PathKind::Arc) => {}
            (PathKind::Dubins(w), PathKind::Dubins(v)) => prop_assert_eq!(w.mirrored(), v),
            (x, y) => return Err(TestCaseError::fail(format!("kinds differ: {x:?} vs {y:?}"))),
        }
        for (s, u) in p.path.segments().iter().zip(q.path.segments()) {
            prop_assert!((s.length - u.length).abs() < 1e-9 && (s.curvature + u.curvature).abs() < 1e-9);
        }
        prop_assert!((p.path.length() - q.path.length()).abs() < 1e-9);
    }

    #[test]
    fn the_sampled_path_never_bends_more_than_the_curvature_limit(l in limits(), a in pose(), b in pose()) {
        let Some((plan, _)) = planned(l, &a, &b) else { return Ok(()) };
        prop_assert!(plan.path.max_abs_curvature() <= l.max_curvature);
        let mut s = Vec::new();
        plan.path.sample_into(l.sample_step_m, &mut s);
        for w in s.windows(2) {
            let ds = w[1].s - w[0].s;
            prop_assert!(ds <= l.sample_step_m + 1e-12);
            prop_assert!(w[0].pose.distance(&w[1].pose) <= ds + 1e-12);
            prop_assert!((w[1].pose.yaw - w[0].pose.yaw).abs() <= l.max_curvature * ds * (1.0 + 1e-9) + 1e-12);
        }
        // Geometric curvature of every triple of samples (Menger: 4·area / product of the sides).
        for w in s.windows(3) {
            let (p, q, r) = (w[0].pose, w[1].pose, w[2].pose);
            let (a_, b_, c_) = (p.distance(&q), q.distance(&r), p.distance(&r));
            if a_.min(b_).min(c_) < 1e-6 { continue; }
            let cross = (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x);
            let k = 2.0 * cross.abs() / (a_ * b_ * c_);
            prop_assert!(k <= l.max_curvature * (1.0 + 1e-6) + 1e-6, "curvature {} at {:?}", k, q);
        }
    }

    #[test]
    fn consecutive_goals_obey_the_heading_and_distance_rules(l in limits(), a in pose(), b in pose()) {
        let Some((plan, samples)) = planned(l, &a, &b) else { return Ok(()) };
        let mut prev_i = 0usize;
        let mut prev_pose = a;
        for (g, &i) in plan.goals.as_slice().iter().zip(plan.goals.sample_indices()) {
            let i = i as usize;
            prop_assert!(i > prev_i);
            prop_assert!(within_rules(&samples[prev_i], &samples[i], &l));
            // Seen from the goals alone: the straight-line step and the net heading change obey the limits.
            prop_assert!(prev_pose.distance(g) <= l.max_displacement_m + SELECT_EPS);
            prop_assert!(angle_diff(g.yaw, prev_pose.yaw).abs() <= l.max_heading_change_rad + SELECT_EPS);
            prev_i = i;
            prev_pose = *g;
        }
        prop_assert_eq!(prev_i, samples.len() - 1);
    }

    #[test]
    fn the_selection_is_greedy_no_goal_could_move_further(l in limits(), a in pose(), b in pose()) {
        let Some((plan, samples)) = planned(l, &a, &b) else { return Ok(()) };
        let idx = plan.goals.sample_indices();
        let mut prev = 0usize;
        for &i in &idx[..idx.len() - 1] {
            let i = i as usize;
            for m in i + 1..samples.len() {
                prop_assert!(
                    !within_rules(&samples[prev], &samples[m], &l),
                    "sample {} (after goal sample {}) also satisfies both rules from {}", m, i, prev
                );
            }
            prev = i;
        }
    }
}

#[test]
fn a_goal_within_four_radii_behind_is_planned_and_every_rule_holds() {
    let l = Limits::default();
    let mut p = Planner::new(l).unwrap();
    for b in [
        Pose2::new(-0.5, 0.2, PI),
        Pose2::new(0.2, -0.3, -2.0),
        Pose2::new(-0.1, 0.0, 0.0),
    ] {
        let plan = p.plan(&Pose2::default(), &b).unwrap();
        assert!(
            matches!(plan.path.kind, PathKind::Dubins(_)),
            "{b:?}: {:?}",
            plan.path.kind
        );
        assert_eq!(*plan.goals.as_slice().last().unwrap(), b);
        assert!(plan.path.max_abs_curvature() <= 3.0);
    }
}

#[test]
fn the_generated_cases_almost_never_exceed_the_goal_capacity() {
    // The properties skip plans refused for needing more than MAX_GOALS goals; make sure that is rare,
    // so they are not vacuous. Same ranges as the strategies.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(99);
    let (mut ok, n) = (0, 2000);
    for _ in 0..n {
        let l = make_limits(
            rng.random_range(0.5..10.0),
            rng.random_range(0.005..0.05),
            rng.random_range(30.0..60.0),
            rng.random_range(1.0..3.0),
            rng.random::<f64>(),
        );
        let mut pose = || {
            Pose2::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-4.0..4.0),
            )
        };
        let (a, b) = (pose(), pose());
        if planned(l, &a, &b).is_some() {
            ok += 1;
        }
    }
    assert!(ok * 100 >= n * 98, "{ok} of {n} planned");
}
