//! Which tag is where: tag id → object, the tag's pose on the object, its printed size; and the object's pose from
//! one sighting.

use glam::{DMat3, DQuat, DVec3};

use crate::detect::TagSighting;
use crate::tags::{BORDER_CELLS, TOTAL_CELLS};

/// A tag on an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagMount {
    pub id: u32,
    pub object: &'static str,
    /// The tag's frame (AprilTag's: x right, y down as printed, z into the tag) in the object frame.
    pub rotation: DMat3,
    pub center: DVec3,
    /// Printed size: the black border's outer edge, m.
    pub size_m: f64,
}

/// The objects and their tags.
#[derive(Debug, Clone, PartialEq)]
pub struct Registry {
    pub mounts: Vec<TagMount>,
    /// Each object's half extents (its box), m.
    pub objects: Vec<(&'static str, DVec3)>,
}

/// The task box: 0.471 × 0.459 × 0.408 m (the holosoma pick-carry-place clip's box, see the MuJoCo scene).
pub const BOX_HALF_EXTENTS: [f64; 3] = [0.2355, 0.2295, 0.204];
/// The printed tag image on each vertical face of the box (white ring included), m.
pub const BOX_TAG_IMAGE_M: f64 = 0.25;
/// Ids of the box's tags on its +x, −x, +y, −y faces, its top (the one the head camera sees when the robot stands
/// at the box to pick it up, and while it carries it) and its bottom (a box that fell on its side can show it).
pub const BOX_TAG_IDS: [u32; 6] = [0, 1, 2, 3, 4, 5];
/// The tag sheets stand this far off the faces (the scene's thin visual geoms), m.
pub const TAG_SHEET_M: f64 = 0.001;

impl Registry {
    /// The task box with a tag centred on each vertical face, printed upright, and one on top.
    pub fn task_box() -> Self {
        let h = DVec3::from(BOX_HALF_EXTENTS);
        let normals = [DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y];
        let mounts = normals
            .iter()
            .zip(BOX_TAG_IDS)
            .map(|(&n, id)| {
                // Seen from outside the face (looking along −n, up +z), the printed tag's right is (−n) × z.
                let right = (-n).cross(DVec3::Z);
                TagMount {
                    id,
                    object: "box",
                    rotation: DMat3::from_cols(right, -DVec3::Z, -n),
                    center: n * (n.abs().dot(h) + 2.0 * TAG_SHEET_M),
                    size_m: BOX_TAG_IMAGE_M * BORDER_CELLS as f64 / TOTAL_CELLS as f64,
                }
            })
            .collect::<Vec<_>>();
        let mut mounts = mounts;
        // On top, printed with its up towards the box's +y (MuJoCo's texture on a box's +z face): right +x, down −y, into −z.
        mounts.push(TagMount {
            id: BOX_TAG_IDS[4],
            object: "box",
            rotation: DMat3::from_cols(DVec3::X, -DVec3::Y, -DVec3::Z),
            center: DVec3::Z * (h.z + 2.0 * TAG_SHEET_M),
            size_m: BOX_TAG_IMAGE_M * BORDER_CELLS as f64 / TOTAL_CELLS as f64,
        });
        // Underneath, seen from below: right +x, down +y, into +z.
        mounts.push(TagMount {
            id: BOX_TAG_IDS[5],
            object: "box",
            rotation: DMat3::from_cols(DVec3::X, DVec3::Y, DVec3::Z),
            center: -DVec3::Z * (h.z + 2.0 * TAG_SHEET_M),
            size_m: BOX_TAG_IMAGE_M * BORDER_CELLS as f64 / TOTAL_CELLS as f64,
        });
        Self {
            mounts,
            objects: vec![("box", h)],
        }
    }

    /// An object's half extents.
    pub fn half_extents(&self, object: &str) -> Option<DVec3> {
        self.objects
            .iter()
            .find(|(name, _)| *name == object)
            .map(|&(_, h)| h)
    }

    pub fn mount(&self, id: u32) -> Option<&TagMount> {
        self.mounts.iter().find(|m| m.id == id)
    }

    pub fn tag_size(&self, id: u32) -> Option<f64> {
        self.mount(id).map(|m| m.size_m)
    }

    /// The object's pose in the world from a sighting and the camera's pose in the world (camera frame: x right,
    /// y down, z forward). `None` for a tag not in the registry.
    pub fn object_pose(
        &self,
        s: &TagSighting,
        cam_rotation: DMat3,
        cam_position: DVec3,
    ) -> Option<(&'static str, DVec3, DQuat)> {
        let m = self.mount(s.id)?;
        // world_T_obj = world_T_cam · cam_T_tag · (obj_T_tag)⁻¹
        let r_wt = cam_rotation * s.rotation;
        let p_wt = cam_position + cam_rotation * s.translation;
        let r_wo = r_wt * m.rotation.transpose();
        let p_wo = p_wt - r_wo * m.center;
        Some((m.object, p_wo, DQuat::from_mat3(&r_wo).normalize()))
    }
}

impl Registry {
    /// The object's pose from the most frontal of `sightings` (the tag whose normal is closest to the line of
    /// sight: an oblique tag's pose is the least certain) that the registry knows.
    pub fn best_object_pose(
        &self,
        sightings: &[TagSighting],
        cam_rotation: DMat3,
        cam_position: DVec3,
    ) -> Option<(&'static str, DVec3, DQuat)> {
        let frontal = |s: &TagSighting| s.rotation.col(2).dot(s.translation.normalize_or_zero());
        sightings
            .iter()
            .filter(|s| self.mount(s.id).is_some())
            .max_by(|a, b| frontal(a).total_cmp(&frontal(b)))
            .and_then(|s| self.object_pose(s, cam_rotation, cam_position))
    }
}
