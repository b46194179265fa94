//! Keyframe retargeting: box-normalised transform and IK, as a service.
