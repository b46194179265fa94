//! onnxruntime (through the project's Python venv) as the reference runtime for parity checks and the
//! benchmark baseline. The venv is found via `KINO_PYTHON` or `<workspace>/.venv/bin/python`.
use std::path::{Path, PathBuf};
use std::process::Command;

use kino_policy::PolicyError;

const ORT_SCRIPT: &str = include_str!("../py/ort_reference.py");

/// The workspace root this crate was built in (or `KINO_ROOT`).
pub fn workspace_root() -> PathBuf {
    match std::env::var_os("KINO_ROOT") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")),
    }
}

/// Where the venv's Python interpreter should be: `KINO_PYTHON`, else `<workspace>/.venv/bin/python`.
pub fn python_path() -> PathBuf {
    match std::env::var_os("KINO_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => workspace_root().join(".venv/bin/python"),
    }
}

/// The venv's Python interpreter; an error that says to run `tools/setup` when it is missing.
pub fn python() -> Result<PathBuf, PolicyError> {
    let p = python_path();
    if p.is_file() {
        Ok(p)
    } else {
        Err(PolicyError::Reference(format!(
            "no Python venv at {} (run tools/setup, or set KINO_PYTHON)",
            p.display()
        )))
    }
}

/// The reference script, written once per process. Tests call this from parallel threads: rewriting the file
/// in place let one thread's Python read it truncated (an empty script exits 0 and writes nothing), so it is
/// written under a unique name, renamed into place atomically, and only once.
fn script_path() -> Result<PathBuf, PolicyError> {
    static SCRIPT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    if let Some(p) = SCRIPT.get() {
        return Ok(p.clone());
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PolicyError::Io { path, source }
    };
    let dir = std::env::temp_dir().join(format!("kino_policy_py_{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let p = dir.join("ort_reference.py");
    let tmp = dir.join(format!(
        "ort_reference.py.{:?}",
        std::thread::current().id()
    ));
    std::fs::write(&tmp, ORT_SCRIPT).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &p).map_err(io(&p))?;
    Ok(SCRIPT.get_or_init(|| p).clone())
}

/// Runs a Python command and returns its stdout.
pub fn run_python(args: &[&std::ffi::OsStr]) -> Result<String, PolicyError> {
    let py = python()?;
    let out = Command::new(&py)
        .args(args)
        .output()
        .map_err(|source| PolicyError::Io {
            path: py.clone(),
            source,
        })?;
    if !out.status.success() {
        return Err(PolicyError::Reference(format!(
            "{} {:?} failed: {}",
            py.display(),
            args,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// onnxruntime on a CSV of input rows (the `kino policy run --raw` convention); writes `out_csv`.
pub fn ort_run(model: &Path, in_csv: &Path, out_csv: &Path) -> Result<(), PolicyError> {
    let s = script_path()?;
    run_python(&[
        s.as_os_str(),
        "run".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--in".as_ref(),
        in_csv.as_os_str(),
        "--out".as_ref(),
        out_csv.as_os_str(),
    ])?;
    Ok(())
}

/// Latency of onnxruntime (1 thread, pinned to `cpu` when given), µs.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct OrtTiming {
    pub onnxruntime: String,
    pub iters: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub min_us: f64,
}

pub fn ort_bench(
    model: &Path,
    iters: usize,
    warmup: usize,
    cpu: Option<usize>,
) -> Result<OrtTiming, PolicyError> {
    let s = script_path()?;
    let (it, wu) = (iters.to_string(), warmup.to_string());
    let mut args: Vec<&std::ffi::OsStr> = vec![
        s.as_os_str(),
        "bench".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--iters".as_ref(),
        it.as_ref(),
        "--warmup".as_ref(),
        wu.as_ref(),
    ];
    let c = cpu.map(|c| c.to_string());
    if let Some(c) = &c {
        args.push("--cpu".as_ref());
        args.push(c.as_ref());
    }
    let out = run_python(&args)?;
    serde_json::from_str(out.trim())
        .map_err(|e| PolicyError::Reference(format!("unexpected bench output {out:?}: {e}")))
}

/// Path of the untrained-policy generator script.
pub fn generator_script() -> PathBuf {
    workspace_root().join("tools/gen_kino_test_policy.py")
}
