//! Corrupted inputs are refused at load time with errors that name what is wrong.
mod common;
use std::path::PathBuf;

use kino_policy::{Policy, PolicyError};
use onnx_protobuf::{Message, ModelProto};
use serde_json::Value;

fn walking_bytes() -> Vec<u8> {
    std::fs::read(common::walking_dir().join("g1_motion_lstm.onnx")).unwrap()
}

fn walking_contract() -> Value {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../weights/unitree_g1_walking.json"
    );
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Writes `<case>.onnx` + `<case>.json` (the sidecar) into a fresh directory and loads it.
fn load_case(case: &str, onnx: &[u8], contract: &Value) -> Result<Policy, PolicyError> {
    let dir = common::cache_dir("corrupt");
    let path: PathBuf = dir.join(format!("{case}.onnx"));
    std::fs::write(&path, onnx).unwrap();
    std::fs::write(
        path.with_extension("json"),
        serde_json::to_string(contract).unwrap(),
    )
    .unwrap();
    Policy::load(&path)
}

fn edit_model(f: impl FnOnce(&mut ModelProto)) -> Vec<u8> {
    let mut m = ModelProto::parse_from_bytes(&walking_bytes()).unwrap();
    f(&mut m);
    m.write_to_bytes().unwrap()
}

#[test]
fn an_unmodified_copy_with_the_walking_sidecar_loads() {
    let p = load_case("ok", &walking_bytes(), &walking_contract()).expect("valid policy");
    assert_eq!(p.contract().decimation, 10);
    assert!(p.contract().source.contains("sidecar"));
}

#[test]
fn a_truncated_onnx_file_is_refused_as_corrupted_protobuf() {
    let b = walking_bytes();
    let err = load_case("truncated", &b[..b.len() / 2], &walking_contract()).unwrap_err();
    assert!(matches!(err, PolicyError::Protobuf { .. }), "{err}");
    assert!(err.to_string().contains("truncated.onnx"), "{err}");
}

#[test]
fn a_weight_tensor_with_the_wrong_shape_is_refused_naming_the_node() {
    let b = edit_model(|m| {
        let g = m.graph.as_mut().unwrap();
        let t = g
            .initializer
            .iter_mut()
            .find(|t| t.name == "actor.2.weight")
            .unwrap();
        t.dims = vec![12, 16]; // 32 inputs expected; keep the byte count consistent with the new shape
        t.raw_data.truncate(12 * 16 * 4);
    });
    let err = load_case("shape", &b, &walking_contract()).unwrap_err();
    assert!(
        matches!(err, PolicyError::Shape { ref node, .. } if node == "/actor/actor.2/Gemm"),
        "{err}"
    );
}

#[test]
fn an_observation_size_that_disagrees_with_the_graph_is_refused() {
    let mut c = walking_contract();
    c["observation"]["terms"].as_array_mut().unwrap().pop(); // drop gait_phase: 45 floats, the graph takes 47
    let err = load_case("obs_size", &walking_bytes(), &c).unwrap_err();
    assert!(
        matches!(err, PolicyError::Binding(ref s) if s.contains("47") && s.contains("45")),
        "{err}"
    );
}

#[test]
fn a_nan_weight_is_refused_naming_the_tensor_and_index() {
    let b = edit_model(|m| {
        let g = m.graph.as_mut().unwrap();
        let t = g
            .initializer
            .iter_mut()
            .find(|t| t.name == "actor.0.weight")
            .unwrap();
        t.raw_data[20..24].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    let err = load_case("nan", &b, &walking_contract()).unwrap_err();
    assert!(
        matches!(err, PolicyError::NonFiniteWeight { ref tensor, index: 5, .. } if tensor == "actor.0.weight"),
        "{err}"
    );
}

#[test]
fn a_joint_name_unknown_to_the_robot_is_refused_naming_it() {
    let mut c = walking_contract();
    c["joint_names"][3] = Value::String("left_knee".into());
    let err = load_case("unknown_joint", &walking_bytes(), &c).unwrap_err();
    assert!(
        matches!(err, PolicyError::UnknownJoint { ref name, index: 3, .. } if name == "left_knee"),
        "{err}"
    );
}

#[test]
fn a_duplicate_joint_name_is_refused_with_both_positions() {
    let mut c = walking_contract();
    c["joint_names"][7] = Value::String("left_hip_roll_joint".into());
    let err = load_case("duplicate", &walking_bytes(), &c).unwrap_err();
    assert!(
        matches!(
            err,
            PolicyError::DuplicateJoint {
                first: 1,
                second: 7,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_missing_key_is_refused_naming_the_key() {
    let mut c = walking_contract();
    c.as_object_mut().unwrap().remove("joint_stiffness");
    let err = load_case("missing_kp", &walking_bytes(), &c).unwrap_err();
    assert!(
        matches!(err, PolicyError::MissingKey { ref key, .. } if key == "joint_stiffness"),
        "{err}"
    );
}

#[test]
fn a_decimation_inconsistent_with_the_policy_period_is_refused() {
    let mut c = walking_contract();
    c["decimation"] = 4.into();
    let err = load_case("decimation", &walking_bytes(), &c).unwrap_err();
    assert!(
        matches!(err, PolicyError::BadKey { ref key, .. } if key == "decimation"),
        "{err}"
    );
}

#[test]
fn an_unsupported_op_is_refused_with_its_name_and_node() {
    let b = edit_model(|m| {
        let g = m.graph.as_mut().unwrap();
        g.node
            .iter_mut()
            .find(|n| n.op_type == "Elu")
            .unwrap()
            .op_type = "Softplus".into();
    });
    let err = load_case("unsupported", &b, &walking_contract()).unwrap_err();
    assert!(
        matches!(err, PolicyError::UnsupportedOp { ref op, ref node, .. } if op == "Softplus" && node == "/actor/actor.1/Elu"),
        "{err}"
    );
}

#[test]
fn a_file_without_sidecar_or_metadata_is_refused_instead_of_guessed() {
    let dir = common::cache_dir("corrupt_bare");
    let path = dir.join("bare.onnx");
    std::fs::write(&path, walking_bytes()).unwrap();
    let _ = std::fs::remove_file(path.with_extension("json"));
    let err = Policy::load(&path).unwrap_err();
    assert!(matches!(err, PolicyError::MissingKey { .. }), "{err}");
}

#[test]
fn the_contract_can_travel_inside_the_onnx_metadata_props() {
    let c = walking_contract();
    let b = edit_model(|m| {
        let mut e = onnx_protobuf::StringStringEntryProto::new();
        e.key = "kino_policy".into();
        e.value = c.to_string();
        m.metadata_props.push(e);
    });
    let dir = common::cache_dir("corrupt_meta");
    let path = dir.join("embedded.onnx");
    std::fs::write(&path, b).unwrap();
    let _ = std::fs::remove_file(path.with_extension("json"));
    let p = Policy::load(&path).expect("contract from metadata_props");
    assert!(p.contract().source.contains("metadata_props"));
    assert_eq!(p.contract().held.len(), 17);
}
