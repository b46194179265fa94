//! The object's pose from a motion-capture system, for a lab that has one: its bridge sends one UDP datagram per
//! pose, a JSON object `{"object": "box", "pos": [x, y, z], "quat": [w, x, y, z]}` in the robot's world frame (the
//! frame of the robot state's root pose — the bridge applies the mocap-to-world transform), metres. A datagram
//! is refused whole, with the reason, when it is longer than [`MAX_DATAGRAM`], is not that object, names an
//! object the registry does not know, or has a non-finite value or a quaternion that is not of unit norm.
use glam::{DQuat, DVec3};

/// Longest datagram accepted, bytes.
pub const MAX_DATAGRAM: usize = 1024;

/// Why a datagram was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MocapError {
    #[error("a mocap datagram of {len} bytes (at most {MAX_DATAGRAM})")]
    TooLong { len: usize },
    #[error("a mocap datagram is not the pose object {{\"object\", \"pos\", \"quat\"}}: {0}")]
    Json(String),
    #[error("mocap {field} is {detail}")]
    Field { field: &'static str, detail: String },
    #[error("mocap object {0:?} is not in the registry")]
    UnknownObject(String),
}

/// One pose from the mocap bridge.
#[derive(Debug, Clone, PartialEq)]
pub struct MocapPose {
    pub object: String,
    pub pos: DVec3,
    pub quat: DQuat,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Wire {
    object: String,
    pos: [f64; 3],
    quat: [f64; 4],
}

/// Parses a datagram; `known` says whether the registry has an object of that name.
pub fn parse(datagram: &[u8], known: impl Fn(&str) -> bool) -> Result<MocapPose, MocapError> {
    if datagram.len() > MAX_DATAGRAM {
        return Err(MocapError::TooLong {
            len: datagram.len(),
        });
    }
    let w: Wire = serde_json::from_slice(datagram).map_err(|e| MocapError::Json(e.to_string()))?;
    if !known(&w.object) {
        return Err(MocapError::UnknownObject(w.object));
    }
    // serde_json reads no NaN or infinity, but a number may overflow to infinity.
    if !w.pos.iter().all(|v| v.is_finite()) {
        return Err(MocapError::Field {
            field: "pos",
            detail: format!("{:?}, not finite", w.pos),
        });
    }
    let n = w.quat.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !n.is_finite() || (n - 1.0).abs() > 1e-3 {
        return Err(MocapError::Field {
            field: "quat",
            detail: format!(
                "{:?}, of norm {n} (w, x, y, z of unit norm expected)",
                w.quat
            ),
        });
    }
    let [qw, qx, qy, qz] = w.quat;
    Ok(MocapPose {
        object: w.object,
        pos: DVec3::from(w.pos),
        quat: DQuat::from_xyzw(qx, qy, qz, qw).normalize(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn box_only(n: &str) -> bool {
        n == "box"
    }

    #[test]
    fn a_pose_datagram_gives_the_objects_position_and_orientation() {
        let p = parse(
            br#"{"object": "box", "pos": [1.5, -0.2, 0.204], "quat": [0.7071068, 0, 0, 0.7071068]}"#,
            box_only,
        )
        .unwrap();
        assert_eq!(p.object, "box");
        assert_eq!(p.pos, DVec3::new(1.5, -0.2, 0.204));
        assert!(
            p.quat
                .angle_between(DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2))
                < 1e-6
        );
    }

    #[test]
    fn malformed_unknown_oversized_or_non_unit_datagrams_are_refused_with_the_reason() {
        let cases: [(&[u8], &str); 7] = [
            (
                b"{\"object\": \"box\", \"pos\": [1, 2], \"quat\": [1, 0, 0, 0]}",
                "not the pose object",
            ),
            (b"not json", "not the pose object"),
            (
                b"{\"object\": \"box\", \"pos\": [1, 2, 3], \"quat\": [1, 0, 0, 0], \"x\": 1}",
                "unknown field",
            ),
            (
                b"{\"object\": \"crate\", \"pos\": [1, 2, 3], \"quat\": [1, 0, 0, 0]}",
                "not in the registry",
            ),
            (
                b"{\"object\": \"box\", \"pos\": [1, 2, 3], \"quat\": [1, 1, 0, 0]}",
                "quat is",
            ),
            (
                b"{\"object\": \"box\", \"pos\": [1e999, 2, 3], \"quat\": [1, 0, 0, 0]}",
                "not the pose object",
            ),
            (
                b"{\"object\": \"box\", \"pos\": [NaN, 2, 3], \"quat\": [1, 0, 0, 0]}",
                "not the pose object",
            ),
        ];
        for (d, want) in cases {
            let e = parse(d, box_only).unwrap_err().to_string();
            assert!(e.contains(want), "{:?}: {e}", String::from_utf8_lossy(d));
        }
        let long = vec![b' '; MAX_DATAGRAM + 1];
        assert_eq!(
            parse(&long, box_only),
            Err(MocapError::TooLong {
                len: MAX_DATAGRAM + 1
            })
        );
    }
}
