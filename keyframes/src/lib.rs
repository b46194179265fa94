//! Motion-clip loading, saliency keyframe extraction, training sampler and the keyframe library.
pub mod bodies;
pub mod clip;
pub mod saliency;
pub mod signal;
pub mod library;
