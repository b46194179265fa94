//! Where the read-only reference data lives (robots, policies, motions beside the workspace): `$KINO_SHARED`, else
//! `shared/` next to the workspace root. For tests, benchmarks and evaluation tools; the product never reads it.
//! Here, in the lowest crate the tools and tests already link, so that the fallback is written once.

use std::path::PathBuf;

/// `$KINO_SHARED`, else `<workspace>/../shared`.
pub fn shared_dir() -> PathBuf {
    std::env::var_os("KINO_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_reference_data_folder_holds_the_robot_descriptions() {
        let d = super::shared_dir();
        assert!(d.join("robots").is_dir(), "{} has no robots/", d.display());
    }
}
