//! Our Dubins solver against an independent implementation, the `dubins_paths` crate (3.3.0).

use core::f64::consts::{FRAC_PI_2, PI, TAU};
use dubins_paths::f64::{DubinsPath as RefPath, Intermediate, PosRot};
use dubins_paths::PathType;
use kino_path_planner::dubins::{self, Normalised, Word};
use kino_path_planner::{angle_diff, Path, Pose2};
use rand::{RngExt, SeedableRng};

const TOL: f64 = 1e-8;

fn ref_word(w: Word) -> PathType {
    match w {
        Word::Lsl => PathType::LSL,
        Word::Lsr => PathType::LSR,
        Word::Rsl => PathType::RSL,
        Word::Rsr => PathType::RSR,
        Word::Rlr => PathType::RLR,
        Word::Lrl => PathType::LRL,
    }
}

fn pr(p: &Pose2) -> PosRot {
    PosRot::from_floats(p.x, p.y, p.yaw)
}

#[derive(Debug, PartialEq)]
enum Outcome {
    /// Same word, same segment lengths.
    Same,
    /// Different labelling of the same curve: equal length and the same poses all along. Happens only in
    /// degenerate cases, e.g. the half loop, where the two circles of LSL coincide, the straight has zero
    /// length and the split of the turn between the first and last arc is arbitrary (atan2(0, 0)).
    SameCurve,
}

/// Both paths trace the same curve: sampled at 64 arc lengths, poses agree within 1e-8.
fn same_curve(ours: &dubins::DubinsPath, theirs: &RefPath) -> bool {
    let path = Path::from_dubins(ours);
    let len = ours.length();
    (len - theirs.length()).abs() <= 1e-9
        && (0..=64).all(|i| {
            let s = len * f64::from(i) / 64.0;
            let (p, q) = (path.sample(s), theirs.sample(s.min(theirs.length())));
            (p.x - q.x()).abs() <= TOL
                && (p.y - q.y()).abs() <= TOL
                && angle_diff(p.yaw, q.rot()).abs() <= TOL
        })
}

/// Compares the shortest paths of both implementations; panics with the case on any disagreement.
fn compare(a: &Pose2, b: &Pose2, rho: f64) -> Outcome {
    let ours = dubins::shortest(a, b, rho).unwrap_or_else(|| panic!("no path {a:?} -> {b:?}"));
    let theirs = RefPath::shortest_from(pr(a), pr(b), rho).expect("reference finds a path");
    let seg_close = (0..3).all(|i| ((ours.params[i] - theirs.param[i]) * rho).abs() <= TOL);
    if ref_word(ours.word) == theirs.path_type && seg_close {
        return Outcome::Same;
    }
    assert!(
        same_curve(&ours, &theirs),
        "{a:?} -> {b:?} rho {rho}: ours {} {:?} ({}), theirs {:?} {:?} ({})",
        ours.word,
        ours.params,
        ours.length(),
        theirs.path_type,
        theirs.param,
        theirs.length()
    );
    Outcome::SameCurve
}

#[test]
fn every_word_of_walkers_monte_carlo_grid_matches_the_reference() {
    let angles = [-FRAC_PI_2, 0.0, FRAC_PI_2];
    let mut feasible = 0;
    for &alpha in &angles {
        for &beta in &angles {
            for &d in &[0.2, 0.6, 1.2, 10.0] {
                let a = Pose2::new(0.0, 0.0, alpha);
                let b = Pose2::new(d, 0.0, beta);
                let ours = Normalised::new(&a, &b, 1.0);
                let theirs = Intermediate::new(pr(&a), pr(&b), 1.0);
                for w in Word::ALL {
                    match (ours.word(w), theirs.word(ref_word(w))) {
                        (Some(o), Ok(t)) => {
                            feasible += 1;
                            for i in 0..3 {
                                // Angles compared modulo 2π: 0 and 2π − ε are the same arc end.
                                let diff = (o[i] - t[i]).abs();
                                assert!(
                                    diff <= TOL || (TAU - diff) <= TOL,
                                    "{w} α {alpha} β {beta} d {d}: {o:?} vs {t:?}"
                                );
                            }
                        }
                        (None, Err(_)) => {}
                        (o, t) => panic!(
                            "{w} α {alpha} β {beta} d {d}: feasibility differs: {o:?} vs {t:?}"
                        ),
                    }
                }
            }
        }
    }
    assert!(feasible > 100, "grid exercised {feasible} feasible words");
}

#[test]
fn named_cases_full_loop_half_loop_lrl_and_degenerate_ones_match_the_reference() {
    let o = Pose2::new(0.0, 0.0, 0.0);
    let r = 2.0;
    let cases = [
        // Full loop: the goal a hair to the right, same heading.
        (o, Pose2::new(0.0, -0.1, 0.0), r),
        // Half loops, both sides.
        (o, Pose2::new(0.0, 2.0 * r, -PI), r),
        (o, Pose2::new(0.0, -2.0 * r, PI), r),
        // LRL: close, facing back.
        (
            Pose2::new(0.0, 0.0, FRAC_PI_2),
            Pose2::new(1.0, 0.0, -FRAC_PI_2),
            1.0,
        ),
        // Straight ahead, straight behind, co-located (same and opposite heading).
        (o, Pose2::new(4.0, 0.0, 0.0), 1.0),
        (o, Pose2::new(-4.0, 0.0, 0.0), 1.0),
        (o, o, 1.0),
        (o, Pose2::new(0.0, 0.0, PI), 1.0),
        // Paper radius, goal within 4ρ at the side.
        (o, Pose2::new(0.3, 0.5, 2.5), 1.0 / 3.0),
    ];
    for (a, b, rho) in cases {
        compare(&a, &b, rho);
    }
    let lrl = dubins::shortest(&cases[3].0, &cases[3].1, 1.0).unwrap();
    assert_eq!(lrl.word, Word::Lrl);
    let full = dubins::shortest(&cases[0].0, &cases[0].1, r).unwrap();
    assert!(full.length() > TAU * r, "a full loop: {full:?}");
}

#[test]
fn shortest_paths_match_the_reference_on_thousands_of_random_pairs() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(20261212);
    let mut wins = std::collections::HashMap::new();
    let mut relabelled = 0;
    let n = 6000;
    for i in 0..n {
        let rho = if i % 2 == 0 {
            1.0 / 3.0
        } else {
            rng.random_range(0.1..2.0)
        };
        let a = Pose2::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-2.0 * PI..2.0 * PI),
        );
        // A third of the goals within 4ρ, where the CCC words compete.
        let reach = if i % 3 == 0 { 4.0 * rho } else { 6.0 };
        let r = reach * rng.random::<f64>().sqrt();
        let ang = rng.random_range(-PI..PI);
        let b = Pose2::new(
            a.x + r * ang.cos(),
            a.y + r * ang.sin(),
            rng.random_range(-PI..PI),
        );
        if compare(&a, &b, rho) != Outcome::Same {
            relabelled += 1;
        }
        *wins
            .entry(dubins::shortest(&a, &b, rho).unwrap().word)
            .or_insert(0) += 1;
    }
    assert_eq!(
        relabelled, 0,
        "random pairs are never degenerate: same word and segments every time"
    );
    for w in Word::ALL {
        assert!(
            wins.get(&w).copied().unwrap_or(0) > 10,
            "{w} won {:?} times of {n}",
            wins.get(&w)
        );
    }
}

#[test]
fn each_word_alone_matches_the_reference_on_random_pairs() {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    for _ in 0..2000 {
        let a = Pose2::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-PI..PI),
        );
        let b = Pose2::new(
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-PI..PI),
        );
        let rho = rng.random_range(0.2..1.5);
        for w in Word::ALL {
            let ours = dubins::path_of_word(&a, &b, rho, w);
            let theirs = RefPath::new(pr(&a), pr(&b), rho, ref_word(w));
            match (ours, theirs) {
                (Some(o), Ok(t)) => {
                    for i in 0..3 {
                        let diff = (o.params[i] - t.param[i]).abs();
                        assert!(
                            diff * rho <= TOL || (TAU - diff) * rho <= TOL,
                            "{w} {a:?} {b:?}: {o:?} vs {t:?}"
                        );
                    }
                }
                (None, Err(_)) => {}
                (o, t) => {
                    panic!("{w} {a:?} -> {b:?} rho {rho}: feasibility differs {o:?} vs {t:?}")
                }
            }
        }
    }
}
