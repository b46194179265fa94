//! Fuzzing of the policy inputs: ONNX files and contract JSON files (never a panic, never an unbounded
//! allocation; an error names the file, or the key / node / tensor it is about).
//!
//! Seeds kept in the repository: `tests/corpus/mlp_29dof.onnx` (a small MLP that satisfies the holosoma
//! contract) and the contracts under `weights/`. Each case mutates a seed (truncation, byte flips, insertions,
//! splices) or is arbitrary bytes.
use std::path::{Path, PathBuf};

use kino_policy::onnx::OnnxModel;
use kino_policy::{LoadOptions, Policy, PolicyContract, PolicyError};
use kino_rt::fuzz::{config, input};
use onnx_protobuf::{Message, ModelProto};
use proptest::prelude::*;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(manifest(rel)).unwrap_or_else(|e| panic!("seed {rel}: {e}"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz_inputs");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

const ONNX: &str = "tests/corpus/mlp_29dof.onnx";
const HOLOSOMA: &str = "../../weights/holosoma_g1_29dof_loco.json";
const WALKING: &str = "../../weights/unitree_g1_walking.json";

/// The error names what it is about: the file for I/O and protobuf damage, else its key, node or tensor.
fn assert_names_file_or_field(e: &PolicyError, path: &Path) {
    let msg = e.to_string();
    let file = path.display().to_string();
    let ok = match e {
        PolicyError::Io { .. } | PolicyError::Protobuf { .. } => msg.contains(&file),
        PolicyError::MissingKey { key, source_desc } => {
            msg.contains(key.as_str()) && source_desc.contains(&file)
        }
        PolicyError::BadKey { key, detail } => {
            msg.contains(key.as_str()) && (detail.contains(&file) || key == "kino_policy")
        }
        PolicyError::UnsupportedOp { node, .. }
        | PolicyError::UnsupportedConfig { node, .. }
        | PolicyError::Shape { node, .. }
        | PolicyError::UnknownValue { node, .. } => msg.contains(node.as_str()),
        PolicyError::Tensor { tensor, .. } | PolicyError::NonFiniteWeight { tensor, .. } => {
            msg.contains(tensor.as_str())
        }
        PolicyError::UnknownJoint { key, name, .. }
        | PolicyError::DuplicateJoint { key, name, .. } => {
            msg.contains(key.as_str()) && msg.contains(name.as_str())
        }
        _ => !msg.is_empty(),
    };
    assert!(ok, "{msg}");
}

#[test]
fn the_seed_corpus_loads() {
    let p = Policy::load_with_contract(manifest(ONNX), manifest(HOLOSOMA), LoadOptions::default())
        .unwrap();
    assert_eq!(p.action_dim(), 29);
    PolicyContract::from_file(&manifest(WALKING)).unwrap();
}

proptest! {
    #![proptest_config(config(300))]

    #[test]
    fn a_truncated_or_corrupted_onnx_file_is_refused_naming_the_file_or_the_tensor_or_node(
        bytes in input(vec![read(ONNX)], 4096)
    ) {
        let path = scratch("policy_case.onnx");
        std::fs::write(&path, &bytes).unwrap();
        match Policy::load_with_contract(&path, manifest(HOLOSOMA), LoadOptions::default()) {
            Ok(p) => prop_assert_eq!(p.action_dim(), 29),
            Err(e) => assert_names_file_or_field(&e, &path),
        }
    }

    #[test]
    fn a_truncated_or_corrupted_contract_file_is_refused_naming_the_file_and_the_key(
        bytes in input(vec![read(HOLOSOMA), read(WALKING)], 2048)
    ) {
        let path = scratch("contract_case.json");
        std::fs::write(&path, &bytes).unwrap();
        if let Err(e) = PolicyContract::from_file(&path) {
            assert_names_file_or_field(&e, &path);
        }
    }
}

// ---- sizes claimed by the file ---------------------------------------------------------------------------------

fn edited(f: impl FnOnce(&mut ModelProto)) -> Vec<u8> {
    let mut m = ModelProto::parse_from_bytes(&read(ONNX)).unwrap();
    f(&mut m);
    m.write_to_bytes().unwrap()
}

#[test]
fn a_weight_whose_dimensions_multiply_past_64_bits_is_refused_naming_the_tensor() {
    // 2³² × 2³² wraps to 0 elements: with an empty payload the size check would pass.
    let b = edited(|m| {
        let t = &mut m.graph.as_mut().unwrap().initializer[1];
        t.dims = vec![1 << 32, 1 << 32];
        t.raw_data.clear();
        t.float_data.clear();
    });
    let e = OnnxModel::from_bytes(&b).unwrap_err();
    assert!(
        matches!(&e, PolicyError::Tensor { tensor, .. } if tensor == "b1"),
        "{e}"
    );
}

#[test]
fn a_graph_input_declaring_a_terabyte_is_refused_before_the_executor_allocates_it() {
    let b = edited(|m| {
        let g = m.graph.as_mut().unwrap();
        let mut extra = g.input[0].clone();
        extra.name = "huge".into();
        let t = match extra.type_.as_mut().unwrap().value.as_mut().unwrap() {
            onnx_protobuf::type_proto::Value::TensorType(t) => t,
            _ => unreachable!(),
        };
        t.shape.as_mut().unwrap().dim[1].value =
            Some(onnx_protobuf::tensor_shape_proto::dimension::Value::DimValue(1 << 40));
        g.input.push(extra);
    });
    let e = OnnxModel::from_bytes(&b).unwrap_err();
    assert!(
        matches!(&e, PolicyError::Tensor { tensor, .. } if tensor == "huge"),
        "{e}"
    );
}

#[test]
fn broadcasting_two_inputs_into_a_huge_tensor_is_refused_as_a_shape_error_of_the_node() {
    // [4096, 1] + [1, 65536] would broadcast to 2²⁸ floats, past the executor's limit.
    let b = edited(|m| {
        let g = m.graph.as_mut().unwrap();
        let decl = |name: &str, d0: i64, d1: i64| {
            let mut v = g.input[0].clone();
            v.name = name.into();
            if let Some(onnx_protobuf::type_proto::Value::TensorType(t)) =
                v.type_.as_mut().unwrap().value.as_mut()
            {
                let dims = &mut t.shape.as_mut().unwrap().dim;
                dims[0].value =
                    Some(onnx_protobuf::tensor_shape_proto::dimension::Value::DimValue(d0));
                dims[1].value =
                    Some(onnx_protobuf::tensor_shape_proto::dimension::Value::DimValue(d1));
            }
            v
        };
        let (a, c) = (decl("a", 4096, 1), decl("c", 1, 65536));
        g.input.push(a);
        g.input.push(c);
        let mut add = onnx_protobuf::NodeProto::new();
        add.name = "wide_add".into();
        add.op_type = "Add".into();
        add.input = vec!["a".into(), "c".into()];
        add.output = vec!["wide".into()];
        g.node.push(add);
    });
    let model = OnnxModel::from_bytes(&b).unwrap();
    let e = kino_policy::compile(&model, kino_policy::CompileOptions::default()).unwrap_err();
    assert!(
        matches!(&e, PolicyError::Shape { node, .. } if node == "wide_add"),
        "{e}"
    );
}
