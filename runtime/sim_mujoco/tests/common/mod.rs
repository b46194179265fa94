//! Test helpers: where the read-only reference data lives.
#![allow(dead_code)]
use std::path::PathBuf;

/// The shared reference data folder (`KINO_SHARED` overrides).
pub fn shared() -> PathBuf {
    std::env::var_os("KINO_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")))
}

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
