//! The G1's head camera (the RealSense D435 on the torso link, site `d435_link` of the description): where it is
//! for a configuration, in the optical frame perception uses, and its colour stream's field of view.
//!
//! Field of view: the D435's colour sensor covers 69° × 42° (H × V, ±3°) at 16:9 (Intel RealSense D400 series
//! datasheet, rev. 10, table "RGB sensor properties"); its 4:3 modes (640 × 480) keep the 42° vertical field, so
//! with square pixels fy = fx = (h/2)/tan(21°) = 625 px at 640 × 480. A unit's own calibration (librealsense
//! `rs2_intrinsics`) replaces these nominal figures on a robot.
use glam::{DMat3, DVec3};

use crate::{Frame, Kinematics, Model, ModelError};

/// Vertical field of view of the colour stream, degrees.
pub const D435_COLOR_VFOV_DEG: f64 = 42.0;

/// The camera's optical centre this far ahead of the `d435_link` site along the site's x axis, m: the site is on
/// the head's surface, and a camera exactly there sees the inside of the head's geometry (MuJoCo's renderer).
pub const HEAD_CAMERA_AHEAD_M: f64 = 0.03;

/// Focal length in pixels of the colour stream at `height` rows (square pixels).
pub fn d435_focal_px(height: usize) -> f64 {
    0.5 * height as f64 / (0.5 * D435_COLOR_VFOV_DEG.to_radians()).tan()
}

/// The head camera of a model: its site and a kinematics buffer.
pub struct HeadCamera {
    model: Model,
    k: Kinematics,
    site: Frame,
}

impl HeadCamera {
    pub fn new(model: Model) -> Result<Self, ModelError> {
        let site = model.frame("d435_link")?;
        let k = model.kinematics();
        Ok(Self { model, k, site })
    }

    /// The camera's position and its looking direction (the site's x axis) for `qpos` (root position, root
    /// quaternion w x y z, joints in SDK order).
    pub fn eye(&mut self, qpos: &[f64]) -> (DVec3, DVec3) {
        self.model.forward(qpos, &mut self.k);
        let (p, r) = self.model.frame_pose(&self.k, self.site);
        let dir = r.x_axis.normalize();
        (p + HEAD_CAMERA_AHEAD_M * dir, dir)
    }

    /// The camera's optical frame in the world for `qpos`: rotation with columns x right, y down, z forward (no
    /// roll: right is horizontal, as MuJoCo's free camera renders it), and position.
    pub fn optical_pose(&mut self, qpos: &[f64]) -> (DMat3, DVec3) {
        let (eye, fwd) = self.eye(qpos);
        let right = fwd.cross(DVec3::Z).normalize_or(DVec3::NEG_Y);
        let down = fwd.cross(right);
        (DMat3::from_cols(right, down, fwd), eye)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_head_camera_looks_forward_and_down_from_above_the_pelvis() {
        let mut cam = HeadCamera::new(Model::g1()).unwrap();
        let mut q = vec![0.0; 36];
        q[2] = 0.76;
        q[3] = 1.0;
        q[7..].copy_from_slice(&crate::default_pose());
        let (r, p) = cam.optical_pose(&q);
        assert!(p.z > 1.0 && p.z < 1.4, "camera height {p}");
        let fwd = r.z_axis;
        assert!(fwd.x > 0.5 && fwd.z < -0.3, "looks forward and down: {fwd}");
        assert!((r.x_axis.z).abs() < 1e-9, "no roll");
        assert!((r.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn at_640_by_480_the_focal_length_is_625_pixels() {
        assert!(
            (d435_focal_px(480) - 625.2).abs() < 0.5,
            "{}",
            d435_focal_px(480)
        );
    }
}
