//! Planar poses and angle arithmetic.

use core::f64::consts::{PI, TAU};

/// A planar pose of the robot root in the world frame: position in metres, yaw in radians
/// (counter-clockwise from +x, about world z).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Euclidean distance between the positions of two poses.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (other.x - self.x).hypot(other.y - self.y)
    }

    /// The same pose with its yaw wrapped to (−π, π].
    pub fn wrapped(self) -> Self {
        Self {
            yaw: wrap_pi(self.yaw),
            ..self
        }
    }

    /// The pose as `[x, y, yaw]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.yaw]
    }
}

/// A rigid motion of the plane: rotation by `angle` about the origin, then translation by (tx, ty).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid2 {
    pub angle: f64,
    pub tx: f64,
    pub ty: f64,
}

impl Rigid2 {
    pub fn apply(&self, p: &Pose2) -> Pose2 {
        let (s, c) = self.angle.sin_cos();
        Pose2 {
            x: c * p.x - s * p.y + self.tx,
            y: s * p.x + c * p.y + self.ty,
            yaw: p.yaw + self.angle,
        }
    }
}

/// `theta` modulo 2π, in [0, 2π).
///
/// `%` keeps the sign of the dividend, so negative inputs are shifted up once; a tiny negative input
/// would round to exactly 2π after the shift, which is folded back to 0 so the range stays half-open.
#[inline]
pub fn mod2pi(theta: f64) -> f64 {
    // Fast paths for the common ranges; they give the same result as the general one (`%` is exact, and
    // so is θ ± 2π on these ranges by Sterbenz' lemma).
    if (0.0..TAU).contains(&theta) {
        return theta;
    }
    if (TAU..2.0 * TAU).contains(&theta) {
        return theta - TAU;
    }
    let r = theta % TAU;
    if r < 0.0 {
        let s = r + TAU;
        if s >= TAU {
            0.0
        } else {
            s
        }
    } else {
        r
    }
}

/// `theta` wrapped to (−π, π].
#[inline]
pub fn wrap_pi(theta: f64) -> f64 {
    let r = mod2pi(theta);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// The signed smallest rotation that takes heading `from` onto heading `to`, in (−π, π].
#[inline]
pub fn angle_diff(to: f64, from: f64) -> f64 {
    wrap_pi(to - from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mod2pi_maps_every_input_into_the_half_open_turn() {
        for &x in &[
            -1e-300,
            -f64::EPSILON,
            -TAU,
            TAU,
            7.0 * PI,
            -7.0 * PI,
            0.0,
            1e6,
            -1e6,
        ] {
            let r = mod2pi(x);
            assert!((0.0..TAU).contains(&r), "mod2pi({x}) = {r}");
            // Same angle: the sine and cosine agree.
            assert!(
                (r.sin() - x.sin()).abs() < 1e-9 && (r.cos() - x.cos()).abs() < 1e-9,
                "{x}"
            );
        }
    }

    #[test]
    fn wrapped_difference_is_the_shortest_signed_rotation() {
        assert!((angle_diff(0.1, -0.1) - 0.2).abs() < 1e-15);
        assert!((angle_diff(-PI + 0.1, PI - 0.1) - 0.2).abs() < 1e-12);
        assert!((angle_diff(PI - 0.1, -PI + 0.1) + 0.2).abs() < 1e-12);
        assert!((angle_diff(3.0 * TAU + 0.5, 0.0) - 0.5).abs() < 1e-12);
        assert_eq!(angle_diff(PI, 0.0), PI);
        assert_eq!(angle_diff(0.0, PI), PI);
    }

    #[test]
    fn rigid_motion_preserves_distances_and_adds_its_angle() {
        let t = Rigid2 {
            angle: 0.7,
            tx: 3.0,
            ty: -2.0,
        };
        let a = Pose2::new(1.0, 2.0, 0.3);
        let b = Pose2::new(-0.5, 4.0, -1.0);
        assert!((t.apply(&a).distance(&t.apply(&b)) - a.distance(&b)).abs() < 1e-12);
        assert!((t.apply(&a).yaw - 1.0).abs() < 1e-15);
    }
}
