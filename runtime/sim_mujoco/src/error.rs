//! Typed errors of the MuJoCo backend.
use std::path::PathBuf;

/// Everything that can go wrong loading, stepping or rendering the MuJoCo plant.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("MuJoCo could not load {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error("scene {scene} has no <model name=\"robot\" file=…> asset to point at a robot model")]
    NoRobotSlot { scene: PathBuf },
    #[error("the model has no free-joint root body `{0}`")]
    NoRoot(String),
    #[error("none of the 29 G1 joints was found in the model")]
    NoJoints,
    #[error("joint `{0}` in the configuration is not a G1 joint")]
    UnknownJoint(String),
    #[error("invalid robot configuration: {0}")]
    Config(String),
    #[error("invalid timestep {0} s (must be finite and > 0)")]
    Timestep(f64),
    #[error("renderer: {0}")]
    Render(String),
    #[error("image buffer holds {got} bytes, {want} needed")]
    BufferSize { got: usize, want: usize },
    #[error("PNG: {0}")]
    Png(#[from] png::EncodingError),
}
