//! Where the holosoma-inference 0.1.3 G1 29-DoF locomotion policies live. The ONNX files are not part of the
//! repository: `tools/setup` installs the PyPI package into the project venv (`--no-deps`; only the model files
//! are used) and writes its folder to `.cache/env.sh` as `KINO_HOLOSOMA_DIR`. Their contract is
//! `weights/holosoma_g1_29dof_loco.json` (facts and sources in `weights/README.md`).
use std::path::PathBuf;
use std::process::Command;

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

    /// Path of the ONNX file inside the installed package.
    pub fn onnx(self) -> Result<PathBuf, PolicyError> {
        let p = package_dir()?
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

/// The installed `holosoma_inference` package folder: `KINO_HOLOSOMA_DIR`, else asked of the venv's Python
/// (`KINO_PYTHON` or `<workspace>/.venv/bin/python`).
pub fn package_dir() -> Result<PathBuf, PolicyError> {
    if let Some(d) = std::env::var_os("KINO_HOLOSOMA_DIR") {
        return Ok(PathBuf::from(d));
    }
    let py = std::env::var_os("KINO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".venv/bin/python"));
    // find_spec locates the package without importing it (its imports need dependencies not installed).
    let out = Command::new(&py)
        .args([
            "-c",
            "import importlib.util, os; s = importlib.util.find_spec('holosoma_inference'); \
             print(os.path.dirname(s.origin) if s else '')",
        ])
        .output()
        .map_err(|source| PolicyError::Io {
            path: py.clone(),
            source,
        })?;
    let dir = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if !out.status.success() || dir.is_empty() {
        return Err(PolicyError::Reference(format!(
            "holosoma_inference is not installed in {} (run tools/setup, or set KINO_HOLOSOMA_DIR)",
            py.display()
        )));
    }
    Ok(PathBuf::from(dir))
}
