//! ONNX file → a small owned IR (graph inputs/outputs, constants, nodes, attributes).
//!
//! Decoding uses the `onnx-protobuf` crate (messages generated from the official `onnx.proto` by rust-protobuf);
//! this module only converts the generated messages into plain Rust data and checks tensor payloads.
use std::path::Path;

use onnx_protobuf::{
    attribute_proto::AttributeType, tensor_shape_proto::dimension, type_proto, Message, ModelProto,
    TensorProto,
};

use crate::PolicyError;

/// A dimension of a graph input or output as declared in the file.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    Fixed(usize),
    /// A named or unknown dimension (e.g. a batch dimension "N"); the executor binds it to 1 (batch 1).
    Symbolic(String),
}

/// A graph input or output.
#[derive(Debug, Clone)]
pub struct ValueDecl {
    pub name: String,
    /// ONNX element type (1 = float).
    pub elem_type: i32,
    pub dims: Vec<Dim>,
}

impl ValueDecl {
    /// Shape with symbolic dimensions bound to 1.
    pub fn bound_shape(&self) -> Vec<usize> {
        self.dims
            .iter()
            .map(|d| if let Dim::Fixed(n) = d { *n } else { 1 })
            .collect()
    }
}

/// The payload of a constant tensor.
#[derive(Debug, Clone, PartialEq)]
pub enum ConstData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

/// An initializer or a `Constant` node's value.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: ConstData,
}

impl ConstTensor {
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// An attribute value; kinds the executor never needs are kept as their type name so errors can cite them.
#[derive(Debug, Clone, PartialEq)]
pub enum AttrValue {
    Float(f32),
    Int(i64),
    Floats(Vec<f32>),
    Ints(Vec<i64>),
    String(String),
    Strings(Vec<String>),
    Tensor(ConstTensor),
    Other(String),
}

#[derive(Debug, Clone)]
pub struct Node {
    /// The node's name, or `#<index>` when the file leaves it empty.
    pub name: String,
    pub op: String,
    pub domain: String,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub attrs: Vec<(String, AttrValue)>,
}

impl Node {
    pub fn attr(&self, name: &str) -> Option<&AttrValue> {
        self.attrs.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

/// One decoded ONNX model.
#[derive(Debug, Clone)]
pub struct OnnxModel {
    pub opset: i64,
    pub producer: String,
    pub metadata: Vec<(String, String)>,
    pub inputs: Vec<ValueDecl>,
    pub outputs: Vec<ValueDecl>,
    pub initializers: Vec<ConstTensor>,
    pub nodes: Vec<Node>,
}

impl OnnxModel {
    /// Reads and decodes an ONNX file.
    pub fn load(path: &Path) -> Result<Self, PolicyError> {
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes).map_err(|e| match e {
            PolicyError::Protobuf { detail, .. } => PolicyError::Protobuf {
                path: path.to_path_buf(),
                detail,
            },
            other => other,
        })
    }

    /// Decodes an ONNX model from memory.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PolicyError> {
        let model = ModelProto::parse_from_bytes(bytes).map_err(|e| PolicyError::Protobuf {
            path: "<memory>".into(),
            detail: e.to_string(),
        })?;
        let graph = model.graph.as_ref().ok_or(PolicyError::NoGraph)?;
        let opset = model
            .opset_import
            .iter()
            .filter(|o| o.domain.is_empty() || o.domain == "ai.onnx")
            .map(|o| o.version)
            .max()
            .unwrap_or(0);
        let metadata = model
            .metadata_props
            .iter()
            .map(|p| (p.key.clone(), p.value.clone()))
            .collect();
        let decl = |v: &onnx_protobuf::ValueInfoProto| -> Result<ValueDecl, PolicyError> {
            let Some(type_proto::Value::TensorType(t)) =
                v.type_.as_ref().and_then(|t| t.value.as_ref())
            else {
                return Err(PolicyError::Tensor {
                    tensor: v.name.clone(),
                    detail: "graph input/output is not a tensor".into(),
                });
            };
            let dims: Vec<Dim> = match t.shape.as_ref() {
                Some(s) => s
                    .dim
                    .iter()
                    .map(|d| match &d.value {
                        Some(dimension::Value::DimValue(n)) if *n > 0 => Dim::Fixed(*n as usize),
                        Some(dimension::Value::DimParam(p)) => Dim::Symbolic(p.clone()),
                        _ => Dim::Symbolic("?".into()),
                    })
                    .collect(),
                None => {
                    return Err(PolicyError::Tensor {
                        tensor: v.name.clone(),
                        detail: "graph input/output declares no shape".into(),
                    })
                }
            };
            // The executor allocates graph inputs and outputs by their declared shape.
            let floats = dims.iter().fold(1u64, |a, d| match d {
                Dim::Fixed(n) => a.saturating_mul(*n as u64),
                Dim::Symbolic(_) => a,
            });
            if floats > crate::compile::MAX_ARENA_FLOATS as u64 {
                return Err(PolicyError::Tensor {
                    tensor: v.name.clone(),
                    detail: format!(
                        "graph input/output declares {floats} elements, more than the executor's limit of {}",
                        crate::compile::MAX_ARENA_FLOATS
                    ),
                });
            }
            Ok(ValueDecl {
                name: v.name.clone(),
                elem_type: t.elem_type,
                dims,
            })
        };
        let initializers: Vec<ConstTensor> = graph
            .initializer
            .iter()
            .map(decode_tensor)
            .collect::<Result<_, _>>()?;
        let inputs = graph
            .input
            .iter()
            .filter(|i| !initializers.iter().any(|c| c.name == i.name))
            .map(decl)
            .collect::<Result<_, _>>()?;
        let outputs = graph.output.iter().map(decl).collect::<Result<_, _>>()?;
        let mut nodes = Vec::with_capacity(graph.node.len());
        for (k, n) in graph.node.iter().enumerate() {
            let name = if n.name.is_empty() {
                format!("#{k}")
            } else {
                n.name.clone()
            };
            let mut attrs = Vec::with_capacity(n.attribute.len());
            for a in &n.attribute {
                attrs.push((a.name.clone(), decode_attr(&name, a)?));
            }
            nodes.push(Node {
                name,
                op: n.op_type.clone(),
                domain: n.domain.clone(),
                inputs: n.input.clone(),
                outputs: n.output.clone(),
                attrs,
            });
        }
        Ok(OnnxModel {
            opset,
            producer: model.producer_name.clone(),
            metadata,
            inputs,
            outputs,
            initializers,
            nodes,
        })
    }
}

fn decode_attr(node: &str, a: &onnx_protobuf::AttributeProto) -> Result<AttrValue, PolicyError> {
    let utf8 = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    Ok(match a.type_.enum_value() {
        Ok(AttributeType::FLOAT) => AttrValue::Float(a.f),
        Ok(AttributeType::INT) => AttrValue::Int(a.i),
        Ok(AttributeType::FLOATS) => AttrValue::Floats(a.floats.clone()),
        Ok(AttributeType::INTS) => AttrValue::Ints(a.ints.clone()),
        Ok(AttributeType::STRING) => AttrValue::String(utf8(&a.s)),
        Ok(AttributeType::STRINGS) => {
            AttrValue::Strings(a.strings.iter().map(|s| utf8(s)).collect())
        }
        Ok(AttributeType::TENSOR) => match a.t.as_ref() {
            Some(t) => AttrValue::Tensor(decode_tensor(t)?),
            None => {
                return Err(PolicyError::Tensor {
                    tensor: format!("{node}.{}", a.name),
                    detail: "tensor attribute without a tensor".into(),
                })
            }
        },
        Ok(other) => AttrValue::Other(format!("{other:?}")),
        Err(code) => AttrValue::Other(format!("unknown attribute type {code}")),
    })
}

/// ONNX `TensorProto.DataType` codes that appear in policies.
const FLOAT: i32 = 1;
const INT32: i32 = 6;
const INT64: i32 = 7;

fn decode_tensor(t: &TensorProto) -> Result<ConstTensor, PolicyError> {
    let err = |detail: String| PolicyError::Tensor {
        tensor: t.name.clone(),
        detail,
    };
    if !t.external_data.is_empty() || t.data_location.value() != 0 {
        return Err(err("weights stored in an external data file are not supported; export with the weights embedded".into()));
    }
    let mut shape = Vec::with_capacity(t.dims.len());
    for &d in &t.dims {
        if d < 0 {
            return Err(err(format!("negative dimension {d}")));
        }
        shape.push(d as usize);
    }
    // Checked: dimensions whose product wraps would pass the size checks below with a tiny payload.
    let numel = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|n| n.checked_mul(8).is_some())
        .ok_or_else(|| {
            err(format!(
                "shape {shape:?} holds more elements than memory can"
            ))
        })?;
    let data = match t.data_type {
        FLOAT => {
            let v: Vec<f32> = if !t.raw_data.is_empty() {
                if t.raw_data.len() != numel * 4 {
                    return Err(err(format!("raw_data holds {} bytes, shape {:?} needs {}", t.raw_data.len(), shape, numel * 4)));
                }
                t.raw_data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
            } else {
                t.float_data.clone()
            };
            if v.len() != numel {
                return Err(err(format!("holds {} floats, shape {:?} needs {}", v.len(), shape, numel)));
            }
            ConstData::F32(v)
        }
        INT64 => {
            let v: Vec<i64> = if !t.raw_data.is_empty() {
                if t.raw_data.len() != numel * 8 {
                    return Err(err(format!("raw_data holds {} bytes, shape {:?} needs {}", t.raw_data.len(), shape, numel * 8)));
                }
                t.raw_data.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().expect("chunk of 8"))).collect()
            } else {
                t.int64_data.clone()
            };
            if v.len() != numel {
                return Err(err(format!("holds {} int64 values, shape {:?} needs {}", v.len(), shape, numel)));
            }
            ConstData::I64(v)
        }
        INT32 => {
            let v: Vec<i64> = if !t.raw_data.is_empty() {
                if t.raw_data.len() != numel * 4 {
                    return Err(err(format!("raw_data holds {} bytes, shape {:?} needs {}", t.raw_data.len(), shape, numel * 4)));
                }
                t.raw_data.chunks_exact(4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i64).collect()
            } else {
                t.int32_data.iter().map(|&x| x as i64).collect()
            };
            if v.len() != numel {
                return Err(err(format!("holds {} int32 values, shape {:?} needs {}", v.len(), shape, numel)));
            }
            ConstData::I64(v)
        }
        other => return Err(err(format!("element type {other} is not supported (float32 weights, int32/int64 shape constants only)"))),
    };
    Ok(ConstTensor {
        name: t.name.clone(),
        shape,
        data,
    })
}
