//! Where the read-only reference data lives (robots, policies, motions beside the workspace): `$KINO_SHARED`, else
//! `shared/` next to the workspace root. For tests, benchmarks and evaluation tools; the product never reads it.
//! Here, in the lowest crate the tools and tests already link, so that the fallback is written once.

use std::path::{Path, PathBuf};

/// `$KINO_SHARED`, else `<workspace>/../shared`.
pub fn shared_dir() -> PathBuf {
    std::env::var_os("KINO_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")))
}

/// Creates a run directory (and any missing parents) that only its owner can read, write or enter: recordings,
/// logs and journals of a run hold the robot's state and commands.
pub fn create_private_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)?;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_run_directory_is_private_to_its_owner() {
        use std::os::unix::fs::PermissionsExt;
        let d = std::env::temp_dir().join(format!("kino-private-{}/run", std::process::id()));
        super::create_private_dir(&d).unwrap();
        let mode = std::fs::metadata(&d).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700, "{mode:o}");
        std::fs::remove_dir_all(d.parent().unwrap()).unwrap();
    }

    #[test]
    fn the_reference_data_folder_holds_the_robot_descriptions() {
        let d = super::shared_dir();
        assert!(d.join("robots").is_dir(), "{} has no robots/", d.display());
    }
}
