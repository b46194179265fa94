//! The box-normalised transform of the paper (eq. `box_retargeting`):
//! T(p) = c* + R* [ (Rᵢᵀ (p − cᵢ)) ⊘ hᵢ ⊙ h* ],
//! which keeps a point's position relative to the object normalised by the object's half-extents.

use glam::{DMat3, DQuat, DVec3};

/// An object frame: centre, orientation and half-extents of its bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxFrame {
    pub center: DVec3,
    pub rot: DQuat,
    pub half: DVec3,
}

/// Why an object frame cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoxError {
    #[error("{which} object: {field} is not finite")]
    NonFinite {
        which: &'static str,
        field: &'static str,
    },
    #[error("{which} object: half-extents {half:?} must all be positive")]
    BadHalfExtents { which: &'static str, half: [f64; 3] },
    #[error("{which} object: quaternion {quat:?} has norm {norm}, not a rotation")]
    BadQuaternion {
        which: &'static str,
        quat: [f64; 4],
        norm: f64,
    },
}

impl BoxFrame {
    /// A checked frame from centre, quaternion (w, x, y, z; normalised here if its norm is within 1 % of 1)
    /// and half-extents. `which` names the frame in errors ("source" / "target").
    pub fn new(
        which: &'static str,
        center: [f64; 3],
        quat: [f64; 4],
        half: [f64; 3],
    ) -> Result<BoxFrame, BoxError> {
        if center.iter().any(|v| !v.is_finite()) {
            return Err(BoxError::NonFinite {
                which,
                field: "centre",
            });
        }
        if quat.iter().any(|v| !v.is_finite()) {
            return Err(BoxError::NonFinite {
                which,
                field: "quaternion",
            });
        }
        if half.iter().any(|v| !v.is_finite()) {
            return Err(BoxError::NonFinite {
                which,
                field: "half-extents",
            });
        }
        if half.iter().any(|&h| h <= 0.0) {
            return Err(BoxError::BadHalfExtents { which, half });
        }
        let norm = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 0.01 {
            return Err(BoxError::BadQuaternion { which, quat, norm });
        }
        Ok(BoxFrame {
            center: DVec3::from(center),
            rot: DQuat::from_xyzw(quat[1], quat[2], quat[3], quat[0]).normalize(),
            half: DVec3::from(half),
        })
    }

    /// A point's coordinates in the box frame divided by the half-extents (±1 on the faces).
    pub fn normalised(&self, p: DVec3) -> DVec3 {
        (self.rot.inverse() * (p - self.center)) / self.half
    }

    /// The world point with the given normalised coordinates.
    pub fn denormalised(&self, n: DVec3) -> DVec3 {
        self.center + self.rot * (n * self.half)
    }
}

/// T_{i→*}: maps points from the source object frame to the target one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxTransform {
    pub source: BoxFrame,
    pub target: BoxFrame,
}

impl BoxTransform {
    pub fn new(source: BoxFrame, target: BoxFrame) -> BoxTransform {
        BoxTransform { source, target }
    }

    /// An end-effector point.
    pub fn point(&self, p: DVec3) -> DVec3 {
        self.target.denormalised(self.source.normalised(p))
    }

    /// The root: only the horizontal coordinates change, the height is kept.
    pub fn root(&self, p: DVec3) -> DVec3 {
        let t = self.point(p);
        DVec3::new(t.x, t.y, p.z)
    }

    /// The rotation that turns the source object into the target one, R* Rᵢᵀ.
    pub fn rotation(&self) -> DQuat {
        self.target.rot * self.source.rot.inverse()
    }

    /// The heading change about world z implied by the object rotation (its yaw part), applied to the root so
    /// the robot turns with the object without tilting.
    pub fn yaw(&self) -> DQuat {
        let r = DMat3::from_quat(self.rotation());
        // Heading of the rotated world x axis; falls back to y when x is (nearly) vertical.
        let x = r.x_axis;
        let yaw = if x.x.hypot(x.y) > 1e-6 {
            x.y.atan2(x.x)
        } else {
            (-r.y_axis.x).atan2(r.y_axis.y)
        };
        DQuat::from_rotation_z(yaw)
    }
}
