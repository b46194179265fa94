//! Shortest Dubins paths (forward-only, curvature-bounded) over the six words.
//!
//! Formulation (LaValle, *Planning Algorithms* §15.3.1; the closed forms are the ones of Walker's
//! `Dubins-Curves`, also used by the `dubins_paths` crate): translate to the start, scale by 1/ρ and
//! rotate the goal onto +x, giving d = D/ρ, α = θ0 − φ, β = θ1 − φ (mod 2π). Each word then has a closed
//! form for its normalised segment lengths (t, p, q) or is infeasible; the path length is ρ(t + p + q).
//!
//! Differences from `dubins_paths` (why this module exists; figures in the README):
//! - sin/cos of α and β come from two `sin_cos` of the headings rotated by the chord direction instead
//!   of five separate trigonometric calls;
//! - every word first gets its middle length p (one `sqrt`/`acos`) and from it a lower bound of its
//!   length (see [`Normalised::lower_bound`]); words are finished (their `atan2`s) in order of that bound
//!   and the search stops once the bound exceeds the best length, while ties still go to the earlier word
//!   of the crate's order, so the choice is the same as evaluating all six;
//! - no `Result`/iterator plumbing, nothing allocated.

use crate::geom::{mod2pi, Pose2};
use core::f64::consts::TAU;

/// One letter of a Dubins word: turn left (counter-clockwise), go straight, turn right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Turn {
    L,
    S,
    R,
}

impl Turn {
    /// Sign of the curvature: +1 left, 0 straight, −1 right.
    pub const fn sign(self) -> f64 {
        match self {
            Turn::L => 1.0,
            Turn::S => 0.0,
            Turn::R => -1.0,
        }
    }

    pub const fn mirrored(self) -> Turn {
        match self {
            Turn::L => Turn::R,
            Turn::S => Turn::S,
            Turn::R => Turn::L,
        }
    }
}

/// The six Dubins words.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Word {
    Lsl,
    Lsr,
    Rsl,
    Rsr,
    Rlr,
    Lrl,
}

impl Word {
    /// Evaluation order, identical to `dubins_paths::PathType::ALL` so that ties resolve the same way.
    pub const ALL: [Word; 6] = [
        Word::Lsl,
        Word::Lsr,
        Word::Rsl,
        Word::Rsr,
        Word::Rlr,
        Word::Lrl,
    ];

    pub const fn letters(self) -> [Turn; 3] {
        use Turn::*;
        match self {
            Word::Lsl => [L, S, L],
            Word::Lsr => [L, S, R],
            Word::Rsl => [R, S, L],
            Word::Rsr => [R, S, R],
            Word::Rlr => [R, L, R],
            Word::Lrl => [L, R, L],
        }
    }

    pub const fn as_str(self) -> &'static str {
        match self {
            Word::Lsl => "LSL",
            Word::Lsr => "LSR",
            Word::Rsl => "RSL",
            Word::Rsr => "RSR",
            Word::Rlr => "RLR",
            Word::Lrl => "LRL",
        }
    }

    /// The word of the mirror-image path (y → −y): every L becomes R and vice versa.
    pub const fn mirrored(self) -> Word {
        match self {
            Word::Lsl => Word::Rsr,
            Word::Lsr => Word::Rsl,
            Word::Rsl => Word::Lsr,
            Word::Rsr => Word::Lsl,
            Word::Rlr => Word::Lrl,
            Word::Lrl => Word::Rlr,
        }
    }

    /// True for the two curve–curve–curve words.
    pub const fn is_ccc(self) -> bool {
        matches!(self, Word::Rlr | Word::Lrl)
    }
}

impl core::fmt::Display for Word {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A Dubins path: start pose, turning radius and the normalised segment lengths of its word.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DubinsPath {
    pub start: Pose2,
    pub rho: f64,
    pub word: Word,
    /// Normalised lengths (t, p, q): segment lengths divided by ρ (for arcs, the turned angle).
    pub params: [f64; 3],
}

impl DubinsPath {
    /// Total length in metres.
    pub fn length(&self) -> f64 {
        (self.params[0] + self.params[1] + self.params[2]) * self.rho
    }

    /// Segment lengths in metres.
    pub fn segment_lengths(&self) -> [f64; 3] {
        self.params.map(|p| p * self.rho)
    }
}

/// The start–goal problem in normalised coordinates, shared by all six words.
#[derive(Clone, Copy, Debug)]
pub struct Normalised {
    pub alpha: f64,
    pub beta: f64,
    pub d: f64,
    sa: f64,
    ca: f64,
    sb: f64,
    cb: f64,
    c_ab: f64,
    d_sq: f64,
}

impl Normalised {
    /// `rho` must be finite and > 0 and the poses finite (the planner checks; this is the inner loop).
    #[inline]
    pub fn new(q0: &Pose2, q1: &Pose2, rho: f64) -> Self {
        let dx = q1.x - q0.x;
        let dy = q1.y - q0.y;
        let dist = (dx * dx + dy * dy).sqrt();
        let d = dist / rho;
        // With co-located points the chord has no direction; any choice works, 0 is the convention.
        let (phi, cphi, sphi) = if dist > 0.0 {
            (dy.atan2(dx), dx / dist, dy / dist)
        } else {
            (0.0, 1.0, 0.0)
        };
        let (s0, c0) = q0.yaw.sin_cos();
        let (s1, c1) = q1.yaw.sin_cos();
        // sin/cos of (θ − φ) by the angle-difference identities.
        let sa = s0 * cphi - c0 * sphi;
        let ca = c0 * cphi + s0 * sphi;
        let sb = s1 * cphi - c1 * sphi;
        let cb = c1 * cphi + s1 * sphi;
        Self {
            alpha: mod2pi(q0.yaw - phi),
            beta: mod2pi(q1.yaw - phi),
            d,
            sa,
            ca,
            sb,
            cb,
            c_ab: ca * cb + sa * sb,
            d_sq: d * d,
        }
    }

    /// Normalised (t, p, q) of `word`, or `None` when the word has no solution.
    pub fn word(&self, word: Word) -> Option<[f64; 3]> {
        self.middle(word).map(|p| self.ends(word, p))
    }

    /// The middle length p of `word` (straight length for CSC, middle arc for CCC), or `None` when the
    /// word has no solution. Needs one `sqrt` or `acos`, no `atan2`.
    #[inline]
    fn middle(&self, word: Word) -> Option<f64> {
        let Self {
            d,
            sa,
            sb,
            c_ab,
            d_sq,
            ..
        } = *self;
        let p_sq = match word {
            Word::Lsl => 2.0 * d * (sa - sb) + 2.0 + d_sq - 2.0 * c_ab,
            Word::Rsr => 2.0 * d * (sb - sa) + 2.0 + d_sq - 2.0 * c_ab,
            Word::Lsr => 2.0 * d * (sa + sb) + 2.0 * c_ab - 2.0 + d_sq,
            Word::Rsl => 2.0 * c_ab - 2.0 + d_sq - 2.0 * d * (sa + sb),
            Word::Rlr | Word::Lrl => {
                let diff = if word == Word::Rlr { sa - sb } else { sb - sa };
                let c = (2.0 * d * diff + 2.0 * c_ab + 6.0 - d_sq) / 8.0;
                return if c.abs() <= 1.0 {
                    Some(mod2pi(TAU - c.acos()))
                } else {
                    None
                };
            }
        };
        if p_sq >= 0.0 {
            Some(p_sq.sqrt())
        } else {
            None
        }
    }

    /// A lower bound of t + p + q from p alone. The end arcs satisfy a congruence modulo 2π (the
    /// heading must turn from α to β): LSL t + q ≡ β − α, RSR ≡ α − β, LRL ≡ β − α + p, RLR ≡ α − β + p;
    /// since t, q ∈ [0, 2π), t + q is at least that residue. LSR/RSL have no such bound without `atan2`.
    #[inline]
    fn lower_bound(&self, word: Word, p: f64) -> f64 {
        let (a, b) = (self.alpha, self.beta);
        p + match word {
            Word::Lsl => mod2pi(b - a),
            Word::Rsr => mod2pi(a - b),
            Word::Lsr | Word::Rsl => 0.0,
            Word::Lrl => mod2pi(b - a + p),
            Word::Rlr => mod2pi(a - b + p),
        }
    }

    /// The end arcs (t, q) of `word` given its middle length p.
    #[inline]
    fn ends(&self, word: Word, p: f64) -> [f64; 3] {
        let Self {
            alpha,
            beta,
            d,
            sa,
            ca,
            sb,
            cb,
            ..
        } = *self;
        match word {
            Word::Lsl => {
                let tmp = (cb - ca).atan2(d + sa - sb);
                [mod2pi(tmp - alpha), p, mod2pi(beta - tmp)]
            }
            Word::Rsr => {
                let tmp = (ca - cb).atan2(d - sa + sb);
                [mod2pi(alpha - tmp), p, mod2pi(tmp - beta)]
            }
            Word::Lsr => {
                let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
                [mod2pi(tmp - alpha), p, mod2pi(tmp - beta)]
            }
            Word::Rsl => {
                let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
                [mod2pi(alpha - tmp), p, mod2pi(beta - tmp)]
            }
            Word::Rlr => {
                let phi = (ca - cb).atan2(d - sa + sb);
                let t = mod2pi(alpha - phi + mod2pi(p / 2.0));
                [t, p, mod2pi(alpha - beta - t + mod2pi(p))]
            }
            Word::Lrl => {
                let phi = (ca - cb).atan2(d + sa - sb);
                let t = mod2pi(-alpha - phi + p / 2.0);
                [t, p, mod2pi(beta - alpha - t + mod2pi(p))]
            }
        }
    }
}

/// Words whose lower bound exceeds the best length by more than this are not finished. The slack
/// covers rounding between the bound and the computed sum, so no word that could tie is skipped.
const PRUNE_SLACK: f64 = 1e-9;

/// The shortest path over all six words. `None` only when no word yields a finite solution, which for
/// finite inputs and ρ > 0 does not happen (LSL and RSR always exist); the caller reports it as an error.
///
/// Words are finished in order of their cheap lower bound and the search stops at the first bound
/// beyond the best length found; equal lengths go to the earlier word of [`Word::ALL`], which is the
/// choice of evaluating all six in that order with a strict `<` (as `dubins_paths` does).
#[inline]
pub fn shortest(q0: &Pose2, q1: &Pose2, rho: f64) -> Option<DubinsPath> {
    let n = Normalised::new(q0, q1, rho);
    let mut p = [0.0f64; 6];
    let mut lb = [f64::INFINITY; 6];
    for (i, w) in Word::ALL.into_iter().enumerate() {
        if let Some(m) = n.middle(w) {
            p[i] = m;
            lb[i] = n.lower_bound(w, m);
        }
    }
    // Insertion sort of the six word indices by (bound, index).
    let mut order = [0usize, 1, 2, 3, 4, 5];
    for i in 1..6 {
        let mut j = i;
        while j > 0 && lb[order[j - 1]] > lb[order[j]] {
            order.swap(j - 1, j);
            j -= 1;
        }
    }
    let mut best: Option<(usize, [f64; 3])> = None;
    let mut best_sum = f64::INFINITY;
    for &i in &order {
        if !lb[i].is_finite() || lb[i] > best_sum + PRUNE_SLACK {
            break;
        }
        let params = n.ends(Word::ALL[i], p[i]);
        let sum = params[0] + params[1] + params[2];
        let earlier_tie = sum == best_sum && best.is_some_and(|(b, _)| i < b);
        if sum < best_sum || earlier_tie {
            best = Some((i, params));
            best_sum = sum;
        }
    }
    best.map(|(i, params)| DubinsPath {
        start: *q0,
        rho,
        word: Word::ALL[i],
        params,
    })
}

/// The path of one given word, if it exists.
pub fn path_of_word(q0: &Pose2, q1: &Pose2, rho: f64, word: Word) -> Option<DubinsPath> {
    Normalised::new(q0, q1, rho)
        .word(word)
        .map(|params| DubinsPath {
            start: *q0,
            rho,
            word,
            params,
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::Path;
    use core::f64::consts::{FRAC_PI_2, PI};

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Start at the origin with heading α and the goal d ahead on +x with heading β, ρ = 1, so the
    /// normalised frame is the world frame.
    fn canonical(alpha: f64, beta: f64, d: f64) -> Normalised {
        Normalised::new(&Pose2::new(0.0, 0.0, alpha), &Pose2::new(d, 0.0, beta), 1.0)
    }

    #[test]
    fn walker_table_rows_for_alpha_beta_minus_half_pi_match_the_published_values() {
        // Spot rows of Walker's Monte-Carlo table (notes/interfaces.md §6).
        let n = canonical(-FRAC_PI_2, -FRAC_PI_2, 10.0);
        let lsl = n.word(Word::Lsl).unwrap();
        assert!(
            close(lsl[0], FRAC_PI_2, 1e-8)
                && close(lsl[1], 10.0, 1e-8)
                && close(lsl[2], 1.5 * PI, 1e-8)
        );
        let lsr = n.word(Word::Lsr).unwrap();
        assert!(close(lsr.iter().sum::<f64>(), 11.3929, 1e-4), "{lsr:?}");
        assert!(
            close(lsr[0], 1.8235, 1e-4)
                && close(lsr[1], 7.7460, 1e-4)
                && close(lsr[2], 1.8235, 1e-4)
        );
        assert!(n.word(Word::Rlr).is_none() && n.word(Word::Lrl).is_none());

        let n = canonical(-FRAC_PI_2, -FRAC_PI_2, 0.2);
        assert!(n.word(Word::Lsr).is_none());
        assert!(close(
            n.word(Word::Rlr).unwrap().iter().sum::<f64>(),
            12.3663,
            1e-4
        ));
        assert!(close(
            n.word(Word::Lrl).unwrap().iter().sum::<f64>(),
            12.3663,
            1e-4
        ));
    }

    #[test]
    fn straight_ahead_is_a_pure_straight_segment() {
        let p = shortest(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(4.0, 0.0, 0.0), 1.0).unwrap();
        assert_eq!(p.word, Word::Lsl);
        assert!(
            close(p.params[0], 0.0, 1e-12)
                && close(p.params[1], 4.0, 1e-12)
                && close(p.params[2], 0.0, 1e-12)
        );
        let p = shortest(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(10.0, 0.0, 0.0), 1.0).unwrap();
        assert!(close(p.length(), 10.0, 1e-12));
    }

    #[test]
    fn a_goal_just_beside_the_start_takes_a_full_loop() {
        let r = 2.0;
        let p = shortest(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(0.0, -0.1, 0.0), r).unwrap();
        assert!(close(p.length(), TAU * r + 0.1, 1e-3), "{p:?}");
    }

    #[test]
    fn a_goal_facing_back_two_radii_to_the_left_is_a_half_loop() {
        let r = 0.5;
        let p = shortest(
            &Pose2::new(0.0, 0.0, 0.0),
            &Pose2::new(0.0, 2.0 * r, -PI),
            r,
        )
        .unwrap();
        assert!(close(p.length(), PI * r, 1e-9), "{p:?}");
        assert_eq!(p.word.letters()[0], Turn::L);
    }

    #[test]
    fn a_goal_close_behind_and_facing_back_picks_lrl() {
        let p = shortest(
            &Pose2::new(0.0, 0.0, FRAC_PI_2),
            &Pose2::new(1.0, 0.0, -FRAC_PI_2),
            1.0,
        )
        .unwrap();
        assert_eq!(p.word, Word::Lrl);
        assert!(p.params[1] > PI, "CCC middle arc exceeds π: {p:?}");
    }

    #[test]
    fn lrl_is_infeasible_far_away() {
        assert!(canonical(0.3, 1.0, 10.0).word(Word::Lrl).is_none());
    }

    #[test]
    fn co_located_poses_yield_a_path() {
        let q = Pose2::new(1.0, 1.0, 0.5);
        let p = shortest(&q, &q, 1.0).unwrap();
        assert!(close(p.length(), 0.0, 1e-12), "{p:?}");
        let p = shortest(&q, &Pose2::new(1.0, 1.0, 2.0), 1.0).unwrap();
        assert!(p.length() > 0.0);
        let end = Path::from_dubins(&p).endpoint();
        assert!(close(end.x, 1.0, 1e-9) && close(end.y, 1.0, 1e-9));
    }

    #[test]
    fn a_larger_radius_gives_a_longer_path() {
        let a = Pose2::new(0.0, 0.0, 0.0);
        let b = Pose2::new(1.0, 1.0, PI);
        assert!(shortest(&a, &b, 2.0).unwrap().length() > shortest(&a, &b, 1.0).unwrap().length());
    }

    #[test]
    fn shortest_is_no_longer_than_any_feasible_word() {
        let a = Pose2::new(0.3, -0.2, 2.0);
        let b = Pose2::new(0.9, 0.4, -2.5);
        let best = shortest(&a, &b, 0.5).unwrap();
        for w in Word::ALL {
            if let Some(p) = path_of_word(&a, &b, 0.5, w) {
                assert!(
                    best.length() <= p.length() + 1e-12,
                    "{w} shorter than {}",
                    best.word
                );
            }
        }
    }

    #[test]
    fn every_feasible_word_ends_at_the_goal_pose() {
        let a = Pose2::new(0.1, 0.2, 0.4);
        let b = Pose2::new(0.8, -0.3, 2.9);
        for w in Word::ALL {
            if let Some(p) = path_of_word(&a, &b, 0.4, w) {
                let e = Path::from_dubins(&p).endpoint();
                assert!(e.distance(&b) < 1e-9, "{w}: {e:?}");
                assert!(
                    crate::geom::angle_diff(e.yaw, b.yaw).abs() < 1e-9,
                    "{w}: {e:?}"
                );
            }
        }
    }

    #[test]
    fn mirrored_words_swap_left_and_right() {
        for w in Word::ALL {
            let m = w.mirrored().letters();
            let l = w.letters();
            for i in 0..3 {
                assert_eq!(m[i], l[i].mirrored());
            }
            assert_eq!(w.mirrored().mirrored(), w);
        }
    }
}
