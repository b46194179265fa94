//! A planned path: up to three constant-curvature segments from a start pose, and its dense sampling.

use crate::dubins::{DubinsPath, Word};
use crate::geom::Pose2;

/// Paths have at most three segments (a Dubins word); an arc has one.
pub const MAX_SEGMENTS: usize = 3;

/// A constant-curvature piece of path: signed curvature (1/m, + turns left) and length (m).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Segment {
    pub curvature: f64,
    pub length: f64,
}

/// Which construction produced the path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathKind {
    /// A single tangent-aligned circular arc (a straight line when the curvature is 0).
    Arc,
    /// The shortest Dubins path, with its word.
    Dubins(Word),
}

impl PathKind {
    pub const fn name(&self) -> &'static str {
        match self {
            PathKind::Arc => "arc",
            PathKind::Dubins(_) => "dubins",
        }
    }

    pub const fn word(&self) -> Option<Word> {
        match self {
            PathKind::Arc => None,
            PathKind::Dubins(w) => Some(*w),
        }
    }
}

/// One dense sample of a path.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Pose on the path. The yaw is continuous along the path (start yaw plus the signed turning so
    /// far, not wrapped), so differences between samples are true heading changes.
    pub pose: Pose2,
    /// Arc length from the start (m).
    pub s: f64,
    /// Accumulated absolute heading change from the start (rad), non-decreasing.
    pub turn: f64,
}

/// sin(u)/u, accurate near 0 where the quotient would lose all digits.
#[inline]
fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 {
        let u2 = u * u;
        1.0 - u2 / 6.0 + u2 * u2 / 120.0
    } else {
        u.sin() / u
    }
}

/// The pose reached after travelling `s` along curvature `k` from `p`. Uses the chord (length
/// s·sinc(ks/2), direction θ + ks/2), which is exact for any k, including k = 0, without cancellation.
#[inline]
pub fn advance(p: &Pose2, k: f64, s: f64) -> Pose2 {
    let half = 0.5 * k * s;
    let chord = s * sinc(half);
    let (sd, cd) = (p.yaw + half).sin_cos();
    Pose2 {
        x: p.x + chord * cd,
        y: p.y + chord * sd,
        yaw: p.yaw + k * s,
    }
}

/// A path from `start`: a kind and its segments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Path {
    pub start: Pose2,
    pub kind: PathKind,
    segs: [Segment; MAX_SEGMENTS],
    n: usize,
}

impl Path {
    /// A single arc of signed curvature `curvature` and `length` metres.
    pub fn arc(start: Pose2, curvature: f64, length: f64) -> Self {
        let mut segs = [Segment::default(); MAX_SEGMENTS];
        segs[0] = Segment { curvature, length };
        Self {
            start,
            kind: PathKind::Arc,
            segs,
            n: 1,
        }
    }

    pub fn from_dubins(p: &DubinsPath) -> Self {
        Self::from_dubins_with_curvature(p, 1.0 / p.rho)
    }

    /// Like [`Path::from_dubins`] with the turning curvature given as `k` (= 1/ρ), so a planner working
    /// from a curvature limit keeps it bit for bit (1/(1/k) may differ from k in the last place).
    pub fn from_dubins_with_curvature(p: &DubinsPath, k: f64) -> Self {
        let letters = p.word.letters();
        let mut segs = [Segment::default(); MAX_SEGMENTS];
        for i in 0..3 {
            segs[i] = Segment {
                curvature: letters[i].sign() * k,
                length: p.params[i] * p.rho,
            };
        }
        Self {
            start: p.start,
            kind: PathKind::Dubins(p.word),
            segs,
            n: 3,
        }
    }

    pub fn segments(&self) -> &[Segment] {
        &self.segs[..self.n]
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        self.segments().iter().map(|s| s.length).sum()
    }

    /// Largest absolute curvature of any segment (1/m).
    pub fn max_abs_curvature(&self) -> f64 {
        self.segments()
            .iter()
            .map(|s| s.curvature.abs())
            .fold(0.0, f64::max)
    }

    /// Pose at the end of the path (continuous yaw).
    pub fn endpoint(&self) -> Pose2 {
        self.segments()
            .iter()
            .fold(self.start, |p, seg| advance(&p, seg.curvature, seg.length))
    }

    /// Pose at arc length `s`, clamped to [0, length].
    pub fn sample(&self, s: f64) -> Pose2 {
        let mut p = self.start;
        let mut rest = s.max(0.0);
        for (i, seg) in self.segments().iter().enumerate() {
            if rest <= seg.length || i + 1 == self.n {
                return advance(&p, seg.curvature, rest.min(seg.length));
            }
            p = advance(&p, seg.curvature, seg.length);
            rest -= seg.length;
        }
        p
    }

    /// Number of samples [`Path::sample_into`] produces for `step`.
    pub fn sample_count(&self, step: f64) -> usize {
        let len = self.length();
        let full = (len / step).floor();
        // Samples at 0, h, …, ⌊L/h⌋h, plus the endpoint unless the last step lands on it; at least the
        // start and the end, so that a zero-length path still has an end to select.
        let n = full as usize + 1;
        if len - full * step > step * 1e-9 || n < 2 {
            n + 1
        } else {
            n
        }
    }

    /// Dense samples at arc lengths 0, h, 2h, … and exactly the endpoint last (appended, after
    /// clearing `out`; `out` keeps its capacity so repeated planning does not allocate).
    ///
    /// Within a segment the samples are generated by rotating the chord direction by the constant
    /// angle k·h per step (one `sin_cos` per segment instead of one per sample); every segment
    /// restarts from its closed-form start pose, so rounding does not carry over between segments.
    pub fn sample_into(&self, step: f64, out: &mut Vec<Sample>) {
        out.clear();
        let total = self.sample_count(step);
        out.reserve(total);
        // Samples strictly before the endpoint are those with index < n_inner.
        let n_inner = total - 1;
        let mut seg_start = self.start;
        let mut seg_s = 0.0;
        let mut seg_turn = 0.0;
        let mut k_idx = 0usize;
        for (i, seg) in self.segments().iter().enumerate() {
            let last_seg = i + 1 == self.n;
            let seg_end_s = seg_s + seg.length;
            let kc = seg.curvature;
            // First sample index in this segment and its local offset.
            if k_idx < n_inner {
                let local0 = k_idx as f64 * step - seg_s;
                if local0 < seg.length || last_seg {
                    let first = advance(&seg_start, kc, local0);
                    let half = 0.5 * kc * step;
                    let (sh, ch) = half.sin_cos();
                    let chord = step * sinc(half);
                    // Rotation by k·h from the half-angle: cos = 1 − 2 sin², sin = 2 sin cos.
                    let (rs, rc) = (2.0 * sh * ch, 1.0 - 2.0 * sh * sh);
                    let (mut uy, mut ux) = (first.yaw + half).sin_cos();
                    let (mut x, mut y) = (first.x, first.y);
                    let mut local = local0;
                    while k_idx < n_inner && (local < seg.length || last_seg) {
                        out.push(Sample {
                            pose: Pose2 {
                                x,
                                y,
                                yaw: seg_start.yaw + kc * local,
                            },
                            s: seg_s + local,
                            turn: seg_turn + kc.abs() * local,
                        });
                        x += chord * ux;
                        y += chord * uy;
                        let nx = rc * ux - rs * uy;
                        uy = rs * ux + rc * uy;
                        ux = nx;
                        k_idx += 1;
                        local = k_idx as f64 * step - seg_s;
                    }
                }
            }
            seg_start = advance(&seg_start, kc, seg.length);
            seg_s = seg_end_s;
            seg_turn += kc.abs() * seg.length;
        }
        out.push(Sample {
            pose: seg_start,
            s: seg_s,
            turn: seg_turn,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dubins::shortest;
    use core::f64::consts::PI;

    #[test]
    fn advance_on_a_left_arc_matches_the_circle_formula() {
        let p = Pose2::new(1.0, 2.0, 0.3);
        let (k, s) = (2.0, 1.1);
        let q = advance(&p, k, s);
        let r = 1.0 / k;
        let ex = p.x + r * ((p.yaw + k * s).sin() - p.yaw.sin());
        let ey = p.y + r * (p.yaw.cos() - (p.yaw + k * s).cos());
        assert!((q.x - ex).abs() < 1e-14 && (q.y - ey).abs() < 1e-14);
        assert!((q.yaw - (0.3 + 2.2)).abs() < 1e-15);
    }

    #[test]
    fn advance_with_tiny_curvature_approaches_the_straight_line() {
        let p = Pose2::new(0.0, 0.0, 0.0);
        let q = advance(&p, 1e-12, 3.0);
        assert!((q.x - 3.0).abs() < 1e-12 && q.y.abs() < 1e-11);
    }

    #[test]
    fn dense_samples_agree_with_closed_form_sampling_and_end_exactly_at_the_endpoint() {
        let a = Pose2::new(0.0, 0.0, 0.0);
        let b = Pose2::new(1.0, -2.0, PI);
        let path = Path::from_dubins(&shortest(&a, &b, 1.0 / 3.0).unwrap());
        let mut out = Vec::new();
        let step = 0.013;
        path.sample_into(step, &mut out);
        assert_eq!(out.len(), path.sample_count(step));
        for (i, smp) in out[..out.len() - 1].iter().enumerate() {
            assert!((smp.s - i as f64 * step).abs() < 1e-12);
            let q = path.sample(smp.s);
            assert!(
                q.distance(&smp.pose) < 1e-12,
                "sample {i}: {q:?} vs {:?}",
                smp.pose
            );
            assert!((q.yaw - smp.pose.yaw).abs() < 1e-12);
        }
        let last = out.last().unwrap();
        assert_eq!(last.pose, path.endpoint());
        assert!((last.s - path.length()).abs() < 1e-12);
        assert!(out
            .windows(2)
            .all(|w| w[1].turn >= w[0].turn && w[1].s > w[0].s));
    }

    #[test]
    fn a_zero_length_path_has_a_start_and_an_end_sample() {
        let p = Path::arc(Pose2::new(1.0, 1.0, 0.0), 0.0, 0.0);
        let mut out = Vec::new();
        p.sample_into(0.02, &mut out);
        assert_eq!(out.len(), 2);
    }

    #[test]
    fn a_length_that_is_a_multiple_of_the_step_does_not_duplicate_the_end() {
        let p = Path::arc(Pose2::new(0.0, 0.0, 0.0), 0.0, 1.0);
        let mut out = Vec::new();
        p.sample_into(0.25, &mut out);
        assert_eq!(out.len(), 5);
        assert_eq!(out[4].pose.x, 1.0);
    }
}
