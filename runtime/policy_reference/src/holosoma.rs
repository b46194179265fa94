//! Where the installed holosoma-inference 0.1.3 package is: `KINO_HOLOSOMA_DIR` (written to `.cache/env.sh` by
//! `tools/setup`), else asked of the venv's Python. `kino_policy::holosoma` takes the folder as a path.
use std::path::PathBuf;
use std::process::Command;

use kino_policy::holosoma::HolosomaLoco;
use kino_policy::PolicyError;

use crate::reference::python_path;

/// The installed `holosoma_inference` package folder: `KINO_HOLOSOMA_DIR`, else asked of the venv's Python
/// (`KINO_PYTHON` or `<workspace>/.venv/bin/python`).
pub fn package_dir() -> Result<PathBuf, PolicyError> {
    if let Some(d) = std::env::var_os("KINO_HOLOSOMA_DIR") {
        return Ok(PathBuf::from(d));
    }
    let py = python_path();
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

/// The ONNX file of variant `v` in the installed package.
pub fn onnx(v: HolosomaLoco) -> Result<PathBuf, PolicyError> {
    v.onnx_in(&package_dir()?)
}
