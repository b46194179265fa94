//! What Foxglove reads without plugins: JSON messages named after its well-known schemas
//! (`foxglove.FrameTransforms`, `foxglove.SceneUpdate`, `foxglove.RawImage`), and one tiny protobuf schema
//! (`kino.PackedMessage { bytes data = 1; }`) that wraps the packed bytes of each bus message.
//!
//! The protobuf descriptor is encoded here by hand (a dozen tags) rather than pulling in a protobuf code
//! generator for one message with one field.

use crate::codec::json_str;
use glam::{DMat3, DQuat, DVec3};
use serde_json::{json, Value};
use std::fmt::Write as _;

/// Full name of the protobuf message wrapping packed bus messages.
pub const PACKED_SCHEMA_NAME: &str = "kino.PackedMessage";

fn varint(mut v: u64, out: &mut Vec<u8>) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn len_field(tag: u32, data: &[u8], out: &mut Vec<u8>) {
    varint(((tag as u64) << 3) | 2, out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

fn int_field(tag: u32, v: u64, out: &mut Vec<u8>) {
    varint((tag as u64) << 3, out);
    varint(v, out);
}

/// The binary `google.protobuf.FileDescriptorSet` declaring `kino.PackedMessage`.
pub fn packed_descriptor_set() -> Vec<u8> {
    // FieldDescriptorProto: name = 1, number = 3, label = 4 (LABEL_OPTIONAL = 1), type = 5 (TYPE_BYTES = 12),
    // json_name = 10.
    let mut field = Vec::new();
    len_field(1, b"data", &mut field);
    int_field(3, 1, &mut field);
    int_field(4, 1, &mut field);
    int_field(5, 12, &mut field);
    len_field(10, b"data", &mut field);
    // DescriptorProto: name = 1, field = 2.
    let mut message = Vec::new();
    len_field(1, b"PackedMessage", &mut message);
    len_field(2, &field, &mut message);
    // FileDescriptorProto: name = 1, package = 2, message_type = 4, syntax = 12.
    let mut file = Vec::new();
    len_field(1, b"kino/packed_message.proto", &mut file);
    len_field(2, b"kino", &mut file);
    len_field(4, &message, &mut file);
    len_field(12, b"proto3", &mut file);
    // FileDescriptorSet: file = 1.
    let mut set = Vec::new();
    len_field(1, &file, &mut set);
    set
}

/// Wraps packed bytes as a `kino.PackedMessage` (field 1, length-delimited).
pub fn packed_message(data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    len_field(1, data, out);
}

/// Unwraps a `kino.PackedMessage`; `None` if it is not one.
pub fn unpack_message(msg: &[u8]) -> Option<&[u8]> {
    if msg.is_empty() {
        // proto3 omits an empty bytes field.
        return Some(msg);
    }
    let (&tag, rest) = msg.split_first()?;
    if tag != 0x0a {
        return None;
    }
    let mut len: u64 = 0;
    let mut shift = 0;
    let mut i = 0;
    loop {
        let b = *rest.get(i)?;
        len |= ((b & 0x7f) as u64) << shift;
        i += 1;
        if b & 0x80 == 0 {
            break;
        }
        shift += 7;
        if shift > 63 {
            return None;
        }
    }
    let body = rest.get(i..)?;
    (body.len() as u64 == len).then_some(body)
}

/// `{sec, nsec}` of a time in ns.
pub fn time_json(ns: u64, out: &mut String) {
    let _ = write!(
        out,
        "{{\"sec\":{},\"nsec\":{}}}",
        ns / 1_000_000_000,
        ns % 1_000_000_000
    );
}

fn vec3_json(v: DVec3, out: &mut String) {
    let _ = write!(out, "{{\"x\":{},\"y\":{},\"z\":{}}}", v.x, v.y, v.z);
}

fn quat_json(q: DQuat, out: &mut String) {
    let _ = write!(
        out,
        "{{\"x\":{},\"y\":{},\"z\":{},\"w\":{}}}",
        q.x, q.y, q.z, q.w
    );
}

/// One parent → child transform.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    pub parent: String,
    pub child: String,
    pub translation: DVec3,
    pub rotation: DQuat,
}

/// The transform of `child` in `parent`'s frame from both world poses.
pub fn relative(
    parent_pos: DVec3,
    parent_rot: DMat3,
    child_pos: DVec3,
    child_rot: DMat3,
) -> (DVec3, DQuat) {
    let inv = parent_rot.transpose();
    (
        inv * (child_pos - parent_pos),
        DQuat::from_mat3(&(inv * child_rot)).normalize(),
    )
}

/// A `foxglove.FrameTransforms` JSON message.
pub fn frame_transforms_json(stamp_ns: u64, tfs: &[Transform], out: &mut String) {
    out.clear();
    out.push_str("{\"transforms\":[");
    for (i, t) in tfs.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str("{\"timestamp\":");
        time_json(stamp_ns, out);
        out.push_str(",\"parent_frame_id\":");
        json_str(&t.parent, out);
        out.push_str(",\"child_frame_id\":");
        json_str(&t.child, out);
        out.push_str(",\"translation\":");
        vec3_json(t.translation, out);
        out.push_str(",\"rotation\":");
        quat_json(t.rotation, out);
        out.push('}');
    }
    out.push_str("]}");
}

/// A cube marker.
#[derive(Debug, Clone, PartialEq)]
pub struct Cube {
    pub pos: DVec3,
    pub rot: DQuat,
    pub size: DVec3,
    pub rgba: [f32; 4],
}

/// An arrow marker along the pose's +x axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrow {
    pub pos: DVec3,
    pub rot: DQuat,
    pub length: f64,
    pub rgba: [f32; 4],
}

/// One `foxglove.SceneEntity` in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Entity {
    pub id: String,
    pub cubes: Vec<Cube>,
    pub arrows: Vec<Arrow>,
    pub text: Option<(DVec3, String)>,
}

fn color_json(c: [f32; 4], out: &mut String) {
    let _ = write!(
        out,
        "{{\"r\":{},\"g\":{},\"b\":{},\"a\":{}}}",
        c[0], c[1], c[2], c[3]
    );
}

fn pose_json(p: DVec3, q: DQuat, out: &mut String) {
    out.push_str("{\"position\":");
    vec3_json(p, out);
    out.push_str(",\"orientation\":");
    quat_json(q, out);
    out.push('}');
}

/// A `foxglove.SceneUpdate` JSON message replacing the given entities (same id = replaced in the panel).
pub fn scene_update_json(stamp_ns: u64, entities: &[Entity], out: &mut String) {
    out.clear();
    out.push_str("{\"deletions\":[],\"entities\":[");
    for (i, e) in entities.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str("{\"timestamp\":");
        time_json(stamp_ns, out);
        out.push_str(",\"frame_id\":\"world\",\"id\":");
        json_str(&e.id, out);
        out.push_str(",\"lifetime\":{\"sec\":0,\"nsec\":0},\"frame_locked\":false,\"metadata\":[],\"arrows\":[");
        for (k, a) in e.arrows.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            out.push_str("{\"pose\":");
            pose_json(a.pos, a.rot, out);
            let _ = write!(
                out,
                ",\"shaft_length\":{},\"shaft_diameter\":{},\"head_length\":{},\"head_diameter\":{},\"color\":",
                a.length * 0.75,
                a.length * 0.06,
                a.length * 0.25,
                a.length * 0.15
            );
            color_json(a.rgba, out);
            out.push('}');
        }
        out.push_str("],\"cubes\":[");
        for (k, c) in e.cubes.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            out.push_str("{\"pose\":");
            pose_json(c.pos, c.rot, out);
            out.push_str(",\"size\":");
            vec3_json(c.size, out);
            out.push_str(",\"color\":");
            color_json(c.rgba, out);
            out.push('}');
        }
        out.push_str("],\"spheres\":[],\"cylinders\":[],\"lines\":[],\"triangles\":[],\"texts\":[");
        if let Some((p, t)) = &e.text {
            out.push_str("{\"pose\":");
            pose_json(*p, DQuat::IDENTITY, out);
            out.push_str(
                ",\"billboard\":true,\"font_size\":14,\"scale_invariant\":true,\"color\":",
            );
            color_json([1.0, 1.0, 1.0, 1.0], out);
            out.push_str(",\"text\":");
            json_str(t, out);
            out.push('}');
        }
        out.push_str("],\"models\":[]}");
    }
    out.push_str("]}");
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding (JSON carries image bytes this way: `contentEncoding: base64`).
pub fn base64(data: &[u8], out: &mut String) {
    out.reserve(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = ((b[0] as u32) << 16) | ((b[1] as u32) << 8) | b[2] as u32;
        out.push(B64[(n >> 18) as usize & 63] as char);
        out.push(B64[(n >> 12) as usize & 63] as char);
        out.push(if c.len() > 1 {
            B64[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if c.len() > 2 {
            B64[n as usize & 63] as char
        } else {
            '='
        });
    }
}

/// A `foxglove.RawImage` JSON message (RGB8).
pub fn raw_image_json(
    stamp_ns: u64,
    frame_id: &str,
    width: u32,
    height: u32,
    rgb: &[u8],
    out: &mut String,
) {
    out.clear();
    out.push_str("{\"timestamp\":");
    time_json(stamp_ns, out);
    out.push_str(",\"frame_id\":");
    json_str(frame_id, out);
    let _ = write!(
        out,
        ",\"width\":{width},\"height\":{height},\"encoding\":\"rgb8\",\"step\":{},\"data\":\"",
        width * 3
    );
    base64(rgb, out);
    out.push_str("\"}");
}

fn time_schema() -> Value {
    json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}})
}

fn xyz_schema() -> Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn quat_schema() -> Value {
    json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}})
}

fn pose_schema() -> Value {
    json!({"type": "object", "properties": {"position": xyz_schema(), "orientation": quat_schema()}})
}

fn color_schema() -> Value {
    json!({"type": "object", "properties": {
        "r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}})
}

/// JSON Schema of `foxglove.FrameTransforms` (the fields this recorder writes).
pub fn frame_transforms_schema() -> Value {
    json!({
        "title": "foxglove.FrameTransforms",
        "type": "object",
        "properties": {"transforms": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": time_schema(),
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": xyz_schema(),
            "rotation": quat_schema()
        }}}}
    })
}

/// JSON Schema of `foxglove.SceneUpdate` (the primitives this recorder writes; the others stay empty).
pub fn scene_update_schema() -> Value {
    let empty = json!({"type": "array", "items": {"type": "object"}});
    json!({
        "title": "foxglove.SceneUpdate",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object"}},
            "entities": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time_schema(),
                "frame_id": {"type": "string"},
                "id": {"type": "string"},
                "lifetime": time_schema(),
                "frame_locked": {"type": "boolean"},
                "metadata": empty,
                "arrows": {"type": "array", "items": {"type": "object", "properties": {
                    "pose": pose_schema(), "shaft_length": {"type": "number"}, "shaft_diameter": {"type": "number"},
                    "head_length": {"type": "number"}, "head_diameter": {"type": "number"}, "color": color_schema()}}},
                "cubes": {"type": "array", "items": {"type": "object", "properties": {
                    "pose": pose_schema(), "size": xyz_schema(), "color": color_schema()}}},
                "spheres": empty, "cylinders": empty, "lines": empty, "triangles": empty,
                "texts": {"type": "array", "items": {"type": "object", "properties": {
                    "pose": pose_schema(), "billboard": {"type": "boolean"}, "font_size": {"type": "number"},
                    "scale_invariant": {"type": "boolean"}, "color": color_schema(), "text": {"type": "string"}}}},
                "models": empty
            }}}
        }
    })
}

/// JSON Schema of `foxglove.RawImage`.
pub fn raw_image_schema() -> Value {
    json!({
        "title": "foxglove.RawImage",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "frame_id": {"type": "string"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "encoding": {"type": "string"},
            "step": {"type": "integer"},
            "data": {"type": "string", "contentEncoding": "base64"}
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_rfc_4648_test_vectors() {
        for (input, expected) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("foobar", "Zm9vYmFy"),
        ] {
            let mut s = String::new();
            base64(input.as_bytes(), &mut s);
            assert_eq!(s, expected);
        }
    }

    #[test]
    fn a_packed_message_unwraps_to_its_payload_for_every_length_class() {
        for n in [0usize, 1, 127, 128, 300, 70_000] {
            let data: Vec<u8> = (0..n).map(|i| (i * 7) as u8).collect();
            let mut msg = Vec::new();
            packed_message(&data, &mut msg);
            assert_eq!(unpack_message(&msg).unwrap(), &data[..]);
        }
        assert!(unpack_message(&[0x12, 0x00]).is_none());
    }

    #[test]
    fn the_written_json_messages_parse_and_carry_the_values() {
        let tf = Transform {
            parent: "world".into(),
            child: "pelvis".into(),
            translation: DVec3::new(1.0, 2.0, 0.75),
            rotation: DQuat::IDENTITY,
        };
        let mut s = String::new();
        frame_transforms_json(3_500_000_000, &[tf], &mut s);
        let v: Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v["transforms"][0]["timestamp"]["sec"], 3);
        assert_eq!(v["transforms"][0]["timestamp"]["nsec"], 500_000_000);
        assert_eq!(v["transforms"][0]["translation"]["z"], 0.75);
        let e = Entity {
            id: "goal".into(),
            cubes: vec![Cube {
                pos: DVec3::ZERO,
                rot: DQuat::IDENTITY,
                size: DVec3::ONE,
                rgba: [1.0; 4],
            }],
            arrows: vec![Arrow {
                pos: DVec3::X,
                rot: DQuat::IDENTITY,
                length: 0.5,
                rgba: [0.0, 1.0, 0.0, 1.0],
            }],
            text: Some((DVec3::Z, "goal 3".into())),
        };
        scene_update_json(1, &[e], &mut s);
        let v: Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v["entities"][0]["texts"][0]["text"], "goal 3");
        assert_eq!(v["entities"][0]["cubes"][0]["size"]["x"], 1.0);
    }

    #[test]
    fn relative_transform_composes_back_to_the_child_world_pose() {
        let pr = DMat3::from_rotation_z(0.7) * DMat3::from_rotation_x(-0.3);
        let pp = DVec3::new(0.5, -1.0, 0.8);
        let cr = pr * DMat3::from_rotation_y(1.1);
        let cp = pp + pr * DVec3::new(0.1, 0.2, -0.3);
        let (t, q) = relative(pp, pr, cp, cr);
        assert!((pp + pr * t - cp).length() < 1e-12);
        assert!((DMat3::from_quat(q) - DMat3::from_rotation_y(1.1)).abs_diff_eq(DMat3::ZERO, 1e-12));
    }
}
