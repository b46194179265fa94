//! Keyframes from a motion clip CSV in the shared/holosoma layout:
//! `time_s, root_x, root_y, root_z, root_qw, root_qx, root_qy, root_qz, <29 joints, SDK order>[, obj_x, obj_y,
//! obj_z, obj_qw, obj_qx, obj_qy, obj_qz]`, one header row.

use crate::retarget::Keyframe;
use glam::{DQuat, DVec3};
use kino_robot::NUM_JOINTS;

/// Why a clip could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClipError {
    #[error("clip has no header row")]
    Empty,
    #[error("clip header: column {0:?} missing")]
    MissingColumn(String),
    #[error("clip row {row}, column {col}: {text:?} is not a number")]
    Number {
        row: usize,
        col: usize,
        text: String,
    },
    #[error("clip has {frames} frames; frame {frame} requested")]
    Frame { frame: usize, frames: usize },
}

/// A parsed clip: one keyframe per row.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub frames: Vec<Keyframe>,
}

impl Clip {
    pub fn parse(text: &str) -> Result<Clip, ClipError> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<&str> = lines
            .next()
            .ok_or(ClipError::Empty)?
            .split(',')
            .map(str::trim)
            .collect();
        let col = |n: &str| {
            header
                .iter()
                .position(|h| *h == n)
                .ok_or_else(|| ClipError::MissingColumn(n.into()))
        };
        let root: Vec<usize> = [
            "root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz",
        ]
        .iter()
        .map(|&n| col(n))
        .collect::<Result<_, _>>()?;
        let joints: Vec<usize> = kino_robot::JOINTS
            .iter()
            .map(|j| col(j.name))
            .collect::<Result<_, _>>()?;
        let obj: Option<Vec<usize>> = [
            "obj_x", "obj_y", "obj_z", "obj_qw", "obj_qx", "obj_qy", "obj_qz",
        ]
        .iter()
        .map(|&n| col(n).ok())
        .collect();
        let mut frames = Vec::new();
        for (r, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            let num = |c: usize| -> Result<f64, ClipError> {
                f.get(c)
                    .and_then(|t| t.trim().parse::<f64>().ok())
                    .ok_or_else(|| ClipError::Number {
                        row: r + 1,
                        col: c,
                        text: f.get(c).unwrap_or(&"").to_string(),
                    })
            };
            let mut q = [0.0; NUM_JOINTS];
            for (k, &c) in joints.iter().enumerate() {
                q[k] = num(c)?;
            }
            let rv: Vec<f64> = root.iter().map(|&c| num(c)).collect::<Result<_, _>>()?;
            let (object_pos, object_quat, has_object) = match &obj {
                Some(o) => {
                    let v: Vec<f64> = o.iter().map(|&c| num(c)).collect::<Result<_, _>>()?;
                    (
                        DVec3::new(v[0], v[1], v[2]),
                        DQuat::from_xyzw(v[4], v[5], v[6], v[3]).normalize(),
                        true,
                    )
                }
                None => (DVec3::ZERO, DQuat::IDENTITY, false),
            };
            frames.push(Keyframe {
                root_pos: DVec3::new(rv[0], rv[1], rv[2]),
                root_quat: DQuat::from_xyzw(rv[4], rv[5], rv[6], rv[3]).normalize(),
                q,
                object_pos,
                object_quat,
                has_object,
            });
        }
        Ok(Clip { frames })
    }

    pub fn frame(&self, i: usize) -> Result<Keyframe, ClipError> {
        self.frames.get(i).copied().ok_or(ClipError::Frame {
            frame: i,
            frames: self.frames.len(),
        })
    }

    /// The first frame where the object is `lift` metres above its height in frame 0 (the box leaving the
    /// floor), if any.
    pub fn lift_off_frame(&self, lift: f64) -> Option<usize> {
        let z0 = self.frames.first()?.object_pos.z;
        self.frames
            .iter()
            .position(|k| k.has_object && k.object_pos.z > z0 + lift)
    }
}

/// A single keyframe as a JSON file (`kino retarget --keyframe-file`): the keyframe plus the half-extents of
/// the object it was recorded with. Quaternions w, x, y, z.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeyframeFile {
    pub root_pos: [f64; 3],
    pub root_quat: [f64; 4],
    pub q: Vec<f64>,
    #[serde(default)]
    pub object_pos: [f64; 3],
    #[serde(default = "identity_quat")]
    pub object_quat: [f64; 4],
    #[serde(default)]
    pub object_half_extents: Option<[f64; 3]>,
    #[serde(default)]
    pub has_object: bool,
}

fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

impl KeyframeFile {
    pub fn keyframe(&self) -> Result<Keyframe, ClipError> {
        let q: [f64; NUM_JOINTS] = self.q.clone().try_into().map_err(|v: Vec<f64>| {
            ClipError::MissingColumn(format!("q: {} joint angles, need {NUM_JOINTS}", v.len()))
        })?;
        let quat = |w: [f64; 4]| DQuat::from_xyzw(w[1], w[2], w[3], w[0]).normalize();
        Ok(Keyframe {
            root_pos: DVec3::from(self.root_pos),
            root_quat: quat(self.root_quat),
            q,
            object_pos: DVec3::from(self.object_pos),
            object_quat: quat(self.object_quat),
            has_object: self.has_object,
        })
    }

    pub fn from_keyframe(k: &Keyframe, half: Option<[f64; 3]>) -> KeyframeFile {
        let w = |q: DQuat| [q.w, q.x, q.y, q.z];
        KeyframeFile {
            root_pos: k.root_pos.to_array(),
            root_quat: w(k.root_quat),
            q: k.q.to_vec(),
            object_pos: k.object_pos.to_array(),
            object_quat: w(k.object_quat),
            object_half_extents: half,
            has_object: k.has_object,
        }
    }
}
