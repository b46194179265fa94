//! The tangent-aligned circular arc: leaves the start along its heading and passes through the goal
//! point.
//!
//! In the start frame the goal is at (lx, ly), chord length c and chord angle φ = atan2(ly, lx). The
//! circle tangent to the heading at the start through the goal has signed curvature κ = 2·ly / c²
//! (= 2 sin φ / c); the arc turns by 2φ, so it arrives with heading θ0 + 2φ, and its length is
//! c·φ / sin φ (= c when φ = 0: the straight line).
//!
//! **Acceptance rule** (the paper says "a tangent-aligned circular arc or, when necessary, the shortest
//! valid Dubins path" and leaves "necessary" open; this is our definition). The arc is used when all hold:
//! 1. the goal is not behind the start: lx ≥ 0, i.e. |φ| ≤ π/2, so the arc turns at most half a circle.
//!    Beyond that the arc is a loop around the goal whose length grows without bound as the goal
//!    approaches the line behind the robot; a Dubins path is the better answer there;
//! 2. its curvature respects the limit: |κ| ≤ κ_max;
//! 3. its arrival heading is acceptable: |wrap(θ0 + 2φ − θ_goal)| ≤ `arc_heading_tol` (default 10°).
//!    The last goal still carries the exact target yaw; the policy absorbs the small residual turn at
//!    the final keyframe, which the greedy selection counts as heading change.
//!
//! The goal at the start (c below 1 nm) is the zero-length arc, accepted when rule 3 holds; otherwise
//! (turn on the spot) it falls to Dubins, which turns within the curvature limit.
//! With `arc_heading_tol = 0` the rule accepts exactly the single-segment curvature-bounded paths
//! (L, S or R), so arcs are then also shortest paths.

use crate::geom::{angle_diff, Pose2};
use crate::path::Path;

/// Below this chord length (m) the goal counts as being at the start.
pub const COINCIDENT_M: f64 = 1e-9;

/// The tangent arc towards the goal point, before the acceptance rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcCandidate {
    /// Signed curvature (1/m, + is left).
    pub curvature: f64,
    /// Length (m).
    pub length: f64,
    /// Heading on arrival (continuous: start yaw plus the turned angle).
    pub end_yaw: f64,
    /// Arrival heading minus goal heading, wrapped to (−π, π].
    pub heading_error: f64,
}

/// The tangent arc from `start` to the goal point, or `None` when the goal is behind (lx < 0).
#[inline]
pub fn candidate(start: &Pose2, goal: &Pose2) -> Option<ArcCandidate> {
    let dx = goal.x - start.x;
    let dy = goal.y - start.y;
    let (s0, c0) = start.yaw.sin_cos();
    let lx = c0 * dx + s0 * dy;
    let ly = -s0 * dx + c0 * dy;
    let c_sq = lx * lx + ly * ly;
    let c = c_sq.sqrt();
    if c < COINCIDENT_M {
        return Some(ArcCandidate {
            curvature: 0.0,
            length: 0.0,
            end_yaw: start.yaw,
            heading_error: angle_diff(start.yaw, goal.yaw),
        });
    }
    if lx < 0.0 {
        return None;
    }
    let phi = ly.atan2(lx);
    let sinc = if phi.abs() < 1e-4 {
        1.0 - phi * phi / 6.0
    } else {
        phi.sin() / phi
    };
    let end_yaw = start.yaw + 2.0 * phi;
    Some(ArcCandidate {
        curvature: 2.0 * ly / c_sq,
        length: c / sinc,
        end_yaw,
        heading_error: angle_diff(end_yaw, goal.yaw),
    })
}

/// The arc as a path when the acceptance rule (module docs) holds.
#[inline]
pub fn accepted(start: &Pose2, goal: &Pose2, max_curvature: f64, heading_tol: f64) -> Option<Path> {
    let a = candidate(start, goal)?;
    if a.curvature.abs() <= max_curvature && a.heading_error.abs() <= heading_tol {
        Some(Path::arc(*start, a.curvature, a.length))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn a_goal_straight_ahead_is_a_straight_arc() {
        let a = candidate(
            &Pose2::new(1.0, 1.0, FRAC_PI_2),
            &Pose2::new(1.0, 4.0, FRAC_PI_2),
        )
        .unwrap();
        assert!(
            a.curvature.abs() < 1e-15
                && (a.length - 3.0).abs() < 1e-12
                && a.heading_error.abs() < 1e-12
        );
    }

    #[test]
    fn a_quarter_circle_arrives_turned_by_ninety_degrees() {
        // Radius 1 to the left: from the origin heading +x to (1, 1) heading +y.
        let a = candidate(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(1.0, 1.0, FRAC_PI_2)).unwrap();
        assert!((a.curvature - 1.0).abs() < 1e-12);
        assert!((a.length - FRAC_PI_2).abs() < 1e-12);
        assert!((a.end_yaw - FRAC_PI_2).abs() < 1e-12 && a.heading_error.abs() < 1e-12);
        let end = Path::arc(Pose2::new(0.0, 0.0, 0.0), a.curvature, a.length).endpoint();
        assert!((end.x - 1.0).abs() < 1e-12 && (end.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_half_circle_is_still_an_arc_but_a_goal_behind_is_not() {
        let a = candidate(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(0.0, -2.0, PI)).unwrap();
        assert!((a.curvature + 1.0).abs() < 1e-12 && (a.length - PI).abs() < 1e-12);
        assert!(candidate(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(-0.01, -2.0, PI)).is_none());
        assert!(candidate(&Pose2::new(0.0, 0.0, 0.0), &Pose2::new(-3.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn the_rule_rejects_too_sharp_arcs_and_wrong_arrival_headings() {
        let s = Pose2::new(0.0, 0.0, 0.0);
        // Radius 0.25 m < 1/3 m.
        assert!(accepted(&s, &Pose2::new(0.25, 0.25, FRAC_PI_2), 3.0, 0.2).is_none());
        // Radius 1 m, but the goal wants to face −y.
        assert!(accepted(&s, &Pose2::new(1.0, 1.0, -FRAC_PI_2), 3.0, 0.2).is_none());
        // Within 0.2 rad of the arrival heading: accepted.
        assert!(accepted(&s, &Pose2::new(1.0, 1.0, FRAC_PI_2 + 0.19), 3.0, 0.2).is_some());
    }

    #[test]
    fn a_goal_at_the_start_is_a_zero_length_arc_only_when_already_facing_it() {
        let s = Pose2::new(2.0, 3.0, 1.0);
        let p = accepted(&s, &Pose2::new(2.0, 3.0, 1.05), 3.0, 0.1).unwrap();
        assert_eq!(p.length(), 0.0);
        assert!(accepted(&s, &Pose2::new(2.0, 3.0, 2.0), 3.0, 0.1).is_none());
    }
}
