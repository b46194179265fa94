//! Motion-clip loading, saliency keyframe extraction, training sampler and the keyframe library.
