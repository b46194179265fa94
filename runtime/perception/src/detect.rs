//! Tag detection and the tag's pose in the camera frame (the AprilTag 3 reference detector and its homography +
//! orthogonal-iteration pose estimate).
//!
//! Camera frame: x right, y down, z forward (the image's rows top to bottom). Tag frame (AprilTag's): origin at the
//! tag's centre, x right and y down as the tag is printed, z into the tag.

use apriltag::{Detector, DetectorBuilder, Family, Image, TagParams};
use glam::{DMat3, DVec3};

use crate::PerceptionError;

/// A pinhole camera (pixels; principal point from the image's top-left corner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraIntrinsics {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl CameraIntrinsics {
    /// Square pixels and a centred principal point from the vertical field of view (MuJoCo's cameras).
    pub fn from_fovy(width: usize, height: usize, fovy_deg: f64) -> Self {
        let f = 0.5 * height as f64 / (0.5 * fovy_deg.to_radians()).tan();
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
        }
    }
}

/// One tag seen in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagSighting {
    pub id: u32,
    /// Bits the decoder corrected (0 for a clean view).
    pub hamming: u32,
    /// The decoder's margin (higher is more certain).
    pub margin: f32,
    /// The tag's pose in the camera frame.
    pub rotation: DMat3,
    pub translation: DVec3,
    /// The tag's corners in the image, pixels.
    pub corners: [[f64; 2]; 4],
}

/// The detector with its image buffer (allocated once for the camera's size).
pub struct TagDetector {
    detector: Detector,
    image: Image,
    intrinsics: CameraIntrinsics,
    /// Detections refused: decoded with corrected bits, too small a margin, or no pose.
    pub rejected: u64,
}

/// Detections with corrected bits or a margin below this are refused (a wrong id is worse than none).
const MIN_MARGIN: f32 = 30.0;

impl TagDetector {
    /// A detector for tag36h11 on images of `intrinsics`' size, using `threads` threads.
    pub fn new(intrinsics: CameraIntrinsics, threads: u8) -> Result<Self, PerceptionError> {
        let mut detector = DetectorBuilder::new()
            .add_family_bits(Family::tag_36h11(), 1)
            .build()
            .map_err(|e| PerceptionError::Detector(e.to_string()))?;
        detector.set_thread_number(threads.max(1));
        detector.set_decimation(1.0);
        detector.set_refine_edges(true);
        let image =
            Image::zeros_with_alignment(intrinsics.width, intrinsics.height, 96).map_err(|e| {
                PerceptionError::Image {
                    width: intrinsics.width,
                    height: intrinsics.height,
                    detail: e.to_string(),
                }
            })?;
        Ok(Self {
            detector,
            image,
            intrinsics,
            rejected: 0,
        })
    }

    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Tags of `tag_size_m` (the black border's outer edge) in an RGB8 image of the camera's size.
    pub fn detect_rgb(
        &mut self,
        rgb: &[u8],
        tag_size_m: impl Fn(u32) -> Option<f64>,
    ) -> Result<Vec<TagSighting>, PerceptionError> {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        if rgb.len() != w * h * 3 {
            return Err(PerceptionError::Image {
                width: w,
                height: h,
                detail: format!("{} bytes, an RGB8 image has {}", rgb.len(), w * h * 3),
            });
        }
        let stride = self.image.stride();
        let buf = self.image.as_slice_mut();
        for y in 0..h {
            for x in 0..w {
                let p = &rgb[(y * w + x) * 3..][..3];
                // ITU-R BT.601 luma.
                buf[y * stride + x] =
                    ((299 * p[0] as u32 + 587 * p[1] as u32 + 114 * p[2] as u32) / 1000) as u8;
            }
        }
        let c = self.intrinsics;
        let mut out = Vec::new();
        for d in self.detector.detect(&self.image) {
            let id = d.id() as u32;
            let size = match tag_size_m(id) {
                Some(s) if d.hamming() == 0 && d.decision_margin() >= MIN_MARGIN => s,
                _ => {
                    self.rejected += 1;
                    continue;
                }
            };
            let Some(pose) = d.estimate_tag_pose(&TagParams {
                tagsize: size,
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
            }) else {
                self.rejected += 1;
                continue;
            };
            let r = pose.rotation().data();
            let t = pose.translation().data();
            // Row-major 3×3 into glam's columns.
            let rotation = DMat3::from_cols(
                DVec3::new(r[0], r[3], r[6]),
                DVec3::new(r[1], r[4], r[7]),
                DVec3::new(r[2], r[5], r[8]),
            );
            out.push(TagSighting {
                id,
                hamming: d.hamming() as u32,
                margin: d.decision_margin(),
                rotation,
                translation: DVec3::new(t[0], t[1], t[2]),
                corners: d.corners(),
            });
        }
        Ok(out)
    }
}
