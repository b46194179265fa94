//! The object as the hands see it: which pair of faces to press, and the grasp points.
//!
//! The box stands upright on the floor; the robot faces one of its vertical faces. The hands press the two
//! vertical faces to the robot's left and right, `depth` behind the near edge (the G1's arms reach only about
//! 0.1 m past the near face with the centre of mass kept over the feet — measured with this IK in MuJoCo), at
//! `below_top` under the top edge, and `squeeze` inside the faces so that the PD error presses them.

use glam::{DMat3, DQuat, DVec3};

/// A box's frame aligned with the robot's approach: `a` points from the robot into the box (horizontal), `b` to
/// the robot's left, `z` up; half extents along them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspFrame {
    pub center: DVec3,
    pub a: DVec3,
    pub b: DVec3,
    pub half: DVec3,
}

/// Grasp geometry, m.
#[derive(Debug, Clone, Copy)]
pub struct GraspGeometry {
    /// Behind the near face, along the approach.
    pub depth: f64,
    /// Below the top face.
    pub below_top: f64,
    /// Inside the side faces (the squeeze).
    pub squeeze: f64,
    /// Outside the side faces before pressing (pre-grasp) and when letting go.
    pub clearance: f64,
}

impl Default for GraspGeometry {
    fn default() -> Self {
        Self {
            depth: 0.10,
            below_top: 0.11,
            squeeze: 0.04,
            clearance: 0.07,
        }
    }
}

impl GraspFrame {
    /// The frame of a box at `pos`/`quat` (w, x, y, z) with `half_extents`, approached from `robot` (a point of the
    /// robot, e.g. the middle of the feet). The box's most vertical axis is its height; of the other two, the one
    /// closest to the approach direction is the depth.
    pub fn of_box(pos: DVec3, quat: [f64; 4], half_extents: DVec3, robot: DVec3) -> Self {
        let r = DMat3::from_quat(DQuat::from_xyzw(quat[1], quat[2], quat[3], quat[0]).normalize());
        let axes = [r.col(0), r.col(1), r.col(2)];
        let up = (0..3)
            .max_by(|&i, &j| axes[i].z.abs().total_cmp(&axes[j].z.abs()))
            .unwrap_or(2);
        let mut to_box = pos - robot;
        to_box.z = 0.0;
        let to_box = to_box.try_normalize().unwrap_or(DVec3::X);
        let (i, j) = match up {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let flat = |v: DVec3| {
            DVec3::new(v.x, v.y, 0.0)
                .try_normalize()
                .unwrap_or(DVec3::X)
        };
        let (ai, aj) = (flat(axes[i]), flat(axes[j]));
        let (depth_axis, width_axis) = if ai.dot(to_box).abs() >= aj.dot(to_box).abs() {
            (i, j)
        } else {
            (j, i)
        };
        let mut a = flat(axes[depth_axis]);
        if a.dot(to_box) < 0.0 {
            a = -a;
        }
        let b = DVec3::Z.cross(a);
        Self {
            center: pos,
            a,
            b,
            half: DVec3::new(
                half_extents[depth_axis],
                half_extents[width_axis],
                half_extents[up],
            ),
        }
    }

    /// A point given in this frame's (a, b, z) coordinates.
    pub fn point(&self, local: DVec3) -> DVec3 {
        self.center + self.a * local.x + self.b * local.y + DVec3::Z * local.z
    }

    /// Local coordinates of a world point.
    pub fn local(&self, p: DVec3) -> DVec3 {
        let d = p - self.center;
        DVec3::new(d.dot(self.a), d.dot(self.b), d.z)
    }

    /// Palm points (left, right) on the side faces; `lateral` > 0 is outside the faces, < 0 inside.
    pub fn palm_points(&self, g: &GraspGeometry, lateral: f64) -> [DVec3; 2] {
        let x = -self.half.x + g.depth;
        let z = self.half.z - g.below_top;
        let y = self.half.y + lateral;
        [
            self.point(DVec3::new(x, y, z)),
            self.point(DVec3::new(x, -y, z)),
        ]
    }

    /// The near face's centre line: the knee plane `a·p ≤ a·near`.
    pub fn near_face_offset(&self) -> f64 {
        self.a.dot(self.center) - self.half.x
    }

    /// The same frame moved to another centre (the box carried or placed), orientation kept.
    pub fn moved_to(&self, center: DVec3) -> Self {
        Self { center, ..*self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_in_front_is_grasped_on_its_left_and_right_faces() {
        let f = GraspFrame::of_box(
            DVec3::new(0.5, 0.0, 0.204),
            [1.0, 0.0, 0.0, 0.0],
            DVec3::new(0.2355, 0.2295, 0.204),
            DVec3::ZERO,
        );
        assert!((f.a - DVec3::X).length() < 1e-12);
        assert!((f.b - DVec3::Y).length() < 1e-12);
        let [l, r] = f.palm_points(&GraspGeometry::default(), -0.04);
        assert!((l.y - (0.2295 - 0.04)).abs() < 1e-12 && (r.y + (0.2295 - 0.04)).abs() < 1e-12);
        assert!((l.x - (0.5 - 0.2355 + 0.10)).abs() < 1e-12);
        assert!((l.z - (0.408 - 0.11)).abs() < 1e-12);
    }

    #[test]
    fn the_depth_axis_is_the_box_axis_closest_to_the_approach_whatever_the_box_yaw() {
        // Box turned 90°: its local y axis now points along world x, the approach direction.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let f = GraspFrame::of_box(
            DVec3::new(0.0, 0.6, 0.2),
            [s, 0.0, 0.0, s],
            DVec3::new(0.3, 0.2, 0.2),
            DVec3::ZERO,
        );
        // Approach along +y: depth = the box's local x (now along world y), half extent 0.3.
        assert!((f.a - DVec3::Y).length() < 1e-9, "{:?}", f.a);
        assert!((f.half.x - 0.3).abs() < 1e-12 && (f.half.y - 0.2).abs() < 1e-12);
        assert!((f.b - (-DVec3::X)).length() < 1e-9);
    }

    #[test]
    fn an_upside_down_box_frame_still_finds_its_height() {
        // The clip's box frame is flipped (local z down): the height is the most vertical axis either way.
        let f = GraspFrame::of_box(
            DVec3::new(0.5, 0.0, 0.2),
            [0.0, 1.0, 0.0, 0.0],
            DVec3::new(0.2355, 0.2295, 0.204),
            DVec3::ZERO,
        );
        assert!((f.half.z - 0.204).abs() < 1e-12);
        assert!((f.a - DVec3::X).length() < 1e-9);
    }
}
