//! The holosoma-inference 0.1.3 G1 29-DoF locomotion policies: their variants, where the ONNX files sit inside
//! the installed package, and the project's contract for them. The ONNX files are not part of the repository:
//! `tools/setup` installs the PyPI package into the project venv (`--no-deps`; only the model files are used) and
//! writes its folder to `.cache/env.sh` as `KINO_HOLOSOMA_DIR`. This crate takes that folder as a path; finding
//! it (the variable, else asking the venv's Python) is `kino_policy_reference::holosoma`, outside the crates the
//! loop links. Their contract is `weights/holosoma_g1_29dof_loco.json` (facts and sources in `weights/README.md`).
use std::path::{Path, PathBuf};

use crate::PolicyError;

/// The two trained variants the package ships for the G1 29-DoF.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HolosomaLoco {
    Ppo,
    FastSac,
}

impl HolosomaLoco {
    pub const ALL: [HolosomaLoco; 2] = [HolosomaLoco::FastSac, HolosomaLoco::Ppo];

    pub fn name(self) -> &'static str {
        match self {
            HolosomaLoco::Ppo => "ppo",
            HolosomaLoco::FastSac => "fastsac",
        }
    }

    /// Path of the ONNX file inside the installed package folder `package_dir`; an error when it is not there.
    pub fn onnx_in(self, package_dir: &Path) -> Result<PathBuf, PolicyError> {
        let p = package_dir
            .join("models/loco/g1_29dof")
            .join(format!("{}_g1_29dof.onnx", self.name()));
        if p.is_file() {
            Ok(p)
        } else {
            Err(PolicyError::Reference(format!(
                "{} is missing: is holosoma-inference 0.1.3 installed (tools/setup)?",
                p.display()
            )))
        }
    }
}

fn workspace_root() -> PathBuf {
    match std::env::var_os("KINO_ROOT") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")),
    }
}

/// The project's contract for both variants.
pub fn contract_path() -> PathBuf {
    workspace_root().join("weights/holosoma_g1_29dof_loco.json")
}
