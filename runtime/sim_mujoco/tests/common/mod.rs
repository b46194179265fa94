//! Test helpers: where the read-only reference data lives.
#![allow(dead_code)]
use std::path::PathBuf;

/// The shared reference data folder (`KINO_SHARED` overrides).
pub use kino_rt::shared_dir as shared;

pub fn scene_12dof() -> PathBuf {
    shared().join("robots/g1_12dof/scene.xml")
}

pub fn robot_12dof() -> PathBuf {
    shared().join("robots/g1_12dof/g1_12dof.xml")
}

pub fn robot_29dof() -> PathBuf {
    shared().join("robots/g1/g1_mjlab_nomesh.xml")
}

pub fn policy_dir() -> PathBuf {
    shared().join("policies/g1_locomotion")
}
