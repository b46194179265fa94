//! Scene loading. The project's scenes (`scenes/*.xml`) hold the world — floor, light, the box, the bucket and a
//! target marker — and take the robot from an MJCF `<model name="robot" file="…"/>` asset attached with
//! `<attach model="robot" …/>`. The robot model is not shipped: [`SceneSpec::robot`] points that asset at the
//! user's G1 file. MJCF attachment compiles the robot as its own spec, so its `meshdir` stays relative to its own
//! file (an `<include>` would resolve it against the scene's folder).
use crate::SimError;
use mujoco_rs::prelude::MjModel;
use std::path::{Path, PathBuf};

/// Folder of the scenes shipped with this crate.
pub fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// A scene file and, optionally, the robot model to put in it.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    pub scene: PathBuf,
    /// Replaces the `file` of the scene's `<model name="robot">` asset. `None`: load the scene as it is (for
    /// instance a complete upstream scene such as the 12-DoF reference `scene.xml`).
    pub robot: Option<PathBuf>,
}

impl SceneSpec {
    /// A complete MJCF loaded as it is.
    pub fn file(scene: impl Into<PathBuf>) -> Self {
        SceneSpec {
            scene: scene.into(),
            robot: None,
        }
    }

    /// A project scene with the given robot model.
    pub fn with_robot(scene: impl Into<PathBuf>, robot: impl Into<PathBuf>) -> Self {
        SceneSpec {
            scene: scene.into(),
            robot: Some(robot.into()),
        }
    }

    /// Compile the scene.
    pub fn load(&self) -> Result<MjModel, SimError> {
        let load_err = |e: &dyn std::fmt::Display| SimError::Load {
            path: self.scene.clone(),
            message: e.to_string(),
        };
        let Some(robot) = &self.robot else {
            return MjModel::from_xml(&self.scene).map_err(|e| load_err(&e));
        };
        let text = std::fs::read_to_string(&self.scene).map_err(|source| SimError::Io {
            path: self.scene.clone(),
            source,
        })?;
        let robot = std::path::absolute(robot).map_err(|source| SimError::Io {
            path: robot.clone(),
            source,
        })?;
        if !robot.is_file() {
            return Err(SimError::Io {
                path: robot,
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "robot model not found"),
            });
        }
        let xml = set_robot_file(&text, &robot.to_string_lossy()).ok_or_else(|| {
            SimError::NoRobotSlot {
                scene: self.scene.clone(),
            }
        })?;
        // The patched scene is compiled from memory, where MuJoCo resolves relative paths against the working
        // directory: the scene's textures (the box's AprilTags) are found through a texture directory set to the
        // scene's own.
        let dir = std::path::absolute(&self.scene)
            .ok()
            .and_then(|p| p.parent().map(|d| d.to_path_buf()))
            .unwrap_or_default();
        let xml = with_texture_dir(&xml, &dir.to_string_lossy());
        MjModel::from_xml_string(&xml).map_err(|e| load_err(&e))
    }
}

/// Adds `<compiler texturedir="DIR/"/>` after the `<mujoco>` tag of a scene that has no compiler element.
fn with_texture_dir(xml: &str, dir: &str) -> String {
    if xml.contains("<compiler") {
        return xml.to_string();
    }
    let Some(open) = xml.find("<mujoco") else {
        return xml.to_string();
    };
    let Some(end) = xml[open..].find('>').map(|e| open + e + 1) else {
        return xml.to_string();
    };
    format!(
        "{}\n  <compiler texturedir=\"{dir}/\"/>{}",
        &xml[..end],
        &xml[end..]
    )
}

/// Replace the `file` attribute of the `<model … name="robot" …>` element. `None` when there is none.
fn set_robot_file(xml: &str, file: &str) -> Option<String> {
    let mut from = 0;
    while let Some(rel) = xml[from..].find("<model") {
        let start = from + rel;
        let end = start + xml[start..].find('>')?;
        let tag = &xml[start..end];
        let is_robot = tag.contains("name=\"robot\"") || tag.contains("name='robot'");
        if is_robot {
            let fpos = tag.find("file=")?;
            let quote = tag.as_bytes().get(fpos + 5).copied()? as char;
            let vstart = fpos + 6;
            let vlen = tag[vstart..].find(quote)?;
            let escaped = file
                .replace('&', "&amp;")
                .replace('"', "&quot;")
                .replace('<', "&lt;")
                .replace('\'', "&apos;");
            let mut out = String::with_capacity(xml.len() + file.len());
            out.push_str(&xml[..start + vstart]);
            out.push_str(&escaped);
            out.push_str(&xml[start + vstart + vlen..]);
            return Some(out);
        }
        from = end;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_robot_asset_file_is_replaced_and_nothing_else() {
        let xml = r#"<mujoco><asset><model name="other" file="a.xml"/><model file='x.xml' name='robot'/></asset></mujoco>"#;
        let out = set_robot_file(xml, "/p/g1 & co.xml").unwrap();
        assert_eq!(
            out,
            r#"<mujoco><asset><model name="other" file="a.xml"/><model file='/p/g1 &amp; co.xml' name='robot'/></asset></mujoco>"#
        );
    }

    #[test]
    fn a_scene_without_a_robot_asset_is_reported() {
        assert!(set_robot_file(
            "<mujoco><asset><model name=\"x\" file=\"a\"/></asset></mujoco>",
            "/r.xml"
        )
        .is_none());
    }
}
