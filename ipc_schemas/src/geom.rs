//! The geometry every crate shares, in the bus conventions: quaternions **w, x, y, z**, world z up, yaw
//! counter-clockwise about world z from +x. One copy of quaternion ↔ yaw, angle wrapping, planar poses and the
//! rotations between world and body frames (it lives here because [`Pose2`] is part of the vocabulary and wraps
//! its yaw).
//!
//! `f64` throughout, except the `_f32` twins the control loop uses on message fields without widening.

use core::f64::consts::{PI, TAU};

/// A planar pose of the robot root in the world frame: position in metres, yaw in radians.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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

/// `theta` wrapped to (−π, π]. An angle already in range comes back unchanged, to the bit.
#[inline]
pub fn wrap_pi(theta: f64) -> f64 {
    if theta > -PI && theta <= PI {
        return theta;
    }
    let r = mod2pi(theta);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// [`wrap_pi`] in `f32`, for the control loop's message fields.
#[inline]
pub fn wrap_pi_f32(theta: f32) -> f32 {
    use core::f32::consts::{PI, TAU};
    let a = theta % TAU;
    if a > PI {
        a - TAU
    } else if a <= -PI {
        a + TAU
    } else {
        a
    }
}

/// The signed smallest rotation that takes heading `from` onto heading `to`, in (−π, π].
#[inline]
pub fn angle_diff(to: f64, from: f64) -> f64 {
    wrap_pi(to - from)
}

/// Yaw of a w, x, y, z quaternion (the heading of its x axis in the floor plane).
#[inline]
pub fn quat_yaw(q: &[f64; 4]) -> f64 {
    (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
}

/// [`quat_yaw`] of a message quaternion, computed in `f64`.
#[inline]
pub fn quat_yaw_of(q: &[f32; 4]) -> f64 {
    quat_yaw(&q.map(f64::from))
}

/// [`quat_yaw`] in `f32`, for the control loop.
#[inline]
pub fn quat_yaw_f32(q: &[f32; 4]) -> f32 {
    (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
}

/// The yaw-only quaternion of `yaw`, w, x, y, z.
#[inline]
pub fn yaw_quat(yaw: f64) -> [f64; 4] {
    let (s, c) = (yaw / 2.0).sin_cos();
    [c, 0.0, 0.0, s]
}

/// [`yaw_quat`] as a message quaternion (computed in `f64`, then narrowed).
#[inline]
pub fn yaw_quat_f32(yaw: f64) -> [f32; 4] {
    yaw_quat(yaw).map(|v| v as f32)
}

/// Tilt (rad): the angle between the body z axis and the world z axis.
#[inline]
pub fn quat_tilt(q: &[f64; 4]) -> f64 {
    let zz = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]);
    zz.clamp(-1.0, 1.0).acos()
}

/// Hamilton product `a ⊗ b`, w x y z.
#[inline]
pub fn quat_mul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// `v` rotated by the unit quaternion `q` (body → world).
#[inline]
pub fn quat_rotate(q: &[f64; 4], v: &[f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    // t = 2 (u × v); v' = v + w t + u × t, u = (x, y, z).
    let t = [
        2.0 * (y * v[2] - z * v[1]),
        2.0 * (z * v[0] - x * v[2]),
        2.0 * (x * v[1] - y * v[0]),
    ];
    [
        v[0] + w * t[0] + (y * t[2] - z * t[1]),
        v[1] + w * t[1] + (z * t[0] - x * t[2]),
        v[2] + w * t[2] + (x * t[1] - y * t[0]),
    ]
}

/// `v` rotated by the inverse of the unit quaternion `q` (world → body).
#[inline]
pub fn quat_rotate_inv(q: &[f64; 4], v: &[f64; 3]) -> [f64; 3] {
    quat_rotate(&[q[0], -q[1], -q[2], -q[3]], v)
}

/// A world-frame planar displacement expressed in the frame of a body with heading `yaw` (x ahead, y left).
#[inline]
pub fn to_heading_frame(yaw: f64, dx: f64, dy: f64) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    [c * dx + s * dy, -s * dx + c * dy]
}

/// A displacement given in the frame of a body with heading `yaw` (x ahead, y left), in the world frame: the inverse
/// of [`to_heading_frame`].
#[inline]
pub fn from_heading_frame(yaw: f64, x: f64, y: f64) -> [f64; 2] {
    let (s, c) = yaw.sin_cos();
    [c * x - s * y, s * x + c * y]
}

/// A world-frame planar displacement expressed in the frame of a body with heading `yaw` (f32, for the loop).
#[inline]
pub fn to_heading_frame_f32(yaw: f32, dx: f32, dy: f32) -> [f32; 2] {
    let (s, c) = yaw.sin_cos();
    [c * dx + s * dy, -s * dx + c * dy]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_displacement_taken_into_a_heading_frame_and_back_is_unchanged_and_ahead_is_along_the_heading(
    ) {
        let [x, y] = to_heading_frame(std::f64::consts::FRAC_PI_2, 0.0, 1.0);
        assert!((x - 1.0).abs() < 1e-12 && y.abs() < 1e-12, "{x} {y}");
        for yaw in [-3.0, -0.4, 0.0, 1.2, 3.1] {
            let [x, y] = to_heading_frame(yaw, 0.3, -0.7);
            let [dx, dy] = from_heading_frame(yaw, x, y);
            assert!((dx - 0.3).abs() < 1e-12 && (dy + 0.7).abs() < 1e-12);
            let f = to_heading_frame_f32(yaw as f32, 0.3, -0.7);
            assert!((f64::from(f[0]) - x).abs() < 1e-6 && (f64::from(f[1]) - y).abs() < 1e-6);
        }
    }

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
    fn wrapping_lands_in_the_half_open_range_in_both_precisions_and_keeps_in_range_angles_exact() {
        for &x in &[
            -7.0 * PI,
            -PI,
            -3.0,
            -0.1,
            0.0,
            0.1,
            3.0,
            PI,
            4.0,
            7.5 * PI,
            1e5,
        ] {
            let w = wrap_pi(x);
            assert!(w > -PI && w <= PI, "wrap_pi({x}) = {w}");
            assert!((w.sin() - x.sin()).abs() < 1e-9 && (w.cos() - x.cos()).abs() < 1e-9);
            let w32 = wrap_pi_f32(x as f32);
            assert!(
                w32 > -core::f32::consts::PI && w32 <= core::f32::consts::PI,
                "{x}: {w32}"
            );
            // Same angle as the f64 result, within f32 precision (which shrinks with the number of turns).
            let tol = 1e-5 + 1e-6 * x.abs();
            let d = (w32 as f64 - w).abs();
            assert!(d < tol || (d - TAU).abs() < tol, "{x}: {w32} vs {w}");
        }
        assert_eq!(wrap_pi(-0.1), -0.1);
        assert_eq!(wrap_pi(-PI), PI);
    }

    #[test]
    fn yaw_survives_a_round_trip_through_a_quaternion() {
        for &yaw in &[-3.0, -1.0, 0.0, 0.5, 2.0, 3.1] {
            assert!((quat_yaw(&yaw_quat(yaw)) - yaw).abs() < 1e-12, "{yaw}");
            assert!(
                (quat_yaw_of(&yaw_quat_f32(yaw)) - yaw).abs() < 1e-6,
                "{yaw}"
            );
            assert!(
                (quat_yaw_f32(&yaw_quat_f32(yaw)) as f64 - yaw).abs() < 1e-5,
                "{yaw}"
            );
        }
    }

    #[test]
    fn rotating_there_and_back_is_the_identity_and_matches_the_quaternion_product() {
        let n = (0.9f64 * 0.9 + 0.1 * 0.1 + 0.3 * 0.3 + 0.2 * 0.2).sqrt();
        let q = [0.9 / n, 0.1 / n, -0.3 / n, 0.2 / n];
        let v = [0.4, -1.2, 2.5];
        let back = quat_rotate_inv(&q, &quat_rotate(&q, &v));
        for k in 0..3 {
            assert!((back[k] - v[k]).abs() < 1e-12);
        }
        // q v q* by Hamilton products.
        let p = quat_mul(
            &quat_mul(&q, &[0.0, v[0], v[1], v[2]]),
            &[q[0], -q[1], -q[2], -q[3]],
        );
        let r = quat_rotate(&q, &v);
        for k in 0..3 {
            assert!((p[k + 1] - r[k]).abs() < 1e-12);
        }
        // A pure yaw turns +x into the heading and leaves the tilt at zero.
        let h = quat_rotate(&yaw_quat(0.7), &[1.0, 0.0, 0.0]);
        assert!((h[1].atan2(h[0]) - 0.7).abs() < 1e-12);
        assert!(quat_tilt(&yaw_quat(0.7)).abs() < 1e-7);
        let b = to_heading_frame_f32(0.7, h[0] as f32, h[1] as f32);
        assert!((b[0] - 1.0).abs() < 1e-6 && b[1].abs() < 1e-6);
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
