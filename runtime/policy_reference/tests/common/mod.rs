//! Shared helpers of the integration tests: the reference data and a scratch folder per test.
#![allow(dead_code)]
use std::path::PathBuf;

/// The released walking policy in the reference data (`KINO_SHARED`, else `../shared`).
pub fn walking_dir() -> PathBuf {
    kino_rt::shared_dir().join("policies/g1_locomotion")
}

/// A scratch folder under the target's test tmpdir (generated policies, CSVs).
pub fn cache_dir(sub: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(sub);
    std::fs::create_dir_all(&d).expect("create cache dir");
    d
}
