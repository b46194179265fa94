//! Typed errors of the policy runtime. Every variant names what failed and where (file, key, node, tensor).
use std::path::PathBuf;

/// Everything that can go wrong loading, compiling or running a policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not a valid ONNX protobuf (truncated or corrupted?): {detail}")]
    Protobuf { path: PathBuf, detail: String },
    #[error("ONNX model has no graph")]
    NoGraph,
    #[error("node '{node}' uses op '{op}' (domain '{domain}'), which the KINO executor does not support")]
    UnsupportedOp {
        node: String,
        op: String,
        domain: String,
    },
    #[error("node '{node}' ({op}): unsupported configuration: {detail}")]
    UnsupportedConfig {
        node: String,
        op: String,
        detail: String,
    },
    #[error("node '{node}' ({op}): shape error: {detail}")]
    Shape {
        node: String,
        op: String,
        detail: String,
    },
    #[error("tensor '{tensor}': {detail}")]
    Tensor { tensor: String, detail: String },
    #[error("tensor '{tensor}' holds a non-finite weight ({value}) at flat index {index}")]
    NonFiniteWeight {
        tensor: String,
        index: usize,
        value: f32,
    },
    #[error(
        "node '{node}' reads '{value}', which no graph input, initializer or earlier node produces"
    )]
    UnknownValue { node: String, value: String },
    #[error("graph output '{0}' is never produced")]
    MissingOutput(String),
    #[error("policy metadata: key '{key}' is missing (looked in {source_desc})")]
    MissingKey { key: String, source_desc: String },
    #[error("policy metadata: key '{key}': {detail}")]
    BadKey { key: String, detail: String },
    #[error(
        "policy metadata: joint '{name}' (key '{key}', position {index}) is not a joint of the G1"
    )]
    UnknownJoint {
        key: String,
        name: String,
        index: usize,
    },
    #[error(
        "policy metadata: joint '{name}' appears twice in '{key}' (positions {first} and {second})"
    )]
    DuplicateJoint {
        key: String,
        name: String,
        first: usize,
        second: usize,
    },
    #[error("policy metadata: observation term '{0}' is not a known term")]
    UnknownTerm(String),
    #[error("policy contract and graph disagree: {0}")]
    Binding(String),
    #[error("input: {0}")]
    Input(String),
    #[error("reference runtime: {0}")]
    Reference(String),
}

impl PolicyError {
    pub(crate) fn bad_key(key: &str, detail: impl Into<String>) -> Self {
        PolicyError::BadKey {
            key: key.to_string(),
            detail: detail.into(),
        }
    }
    pub(crate) fn shape(node: &str, op: &str, detail: impl Into<String>) -> Self {
        PolicyError::Shape {
            node: node.to_string(),
            op: op.to_string(),
            detail: detail.into(),
        }
    }
    pub(crate) fn config(node: &str, op: &str, detail: impl Into<String>) -> Self {
        PolicyError::UnsupportedConfig {
            node: node.to_string(),
            op: op.to_string(),
            detail: detail.into(),
        }
    }
}
