//! Shared helpers of the integration tests: locating the reference data, reading `.npz`, finding the venv.
#![allow(dead_code)]
use std::io::Read;
use std::path::PathBuf;

/// `shared/` beside the repository (override with KINO_SHARED).
pub use kino_rt::shared_dir as shared;

pub fn walking_dir() -> PathBuf {
    shared().join("policies/g1_locomotion")
}

/// An array of an `.npz` archive as f64, with its shape.
pub fn npz_array(path: &std::path::Path, name: &str) -> (Vec<u64>, Vec<f64>) {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
    let mut z = zip::ZipArchive::new(f).expect("npz is a zip archive");
    let mut entry = z
        .by_name(&format!("{name}.npy"))
        .unwrap_or_else(|_| panic!("{name}.npy in {}", path.display()));
    let mut bytes = Vec::new();
    entry.read_to_end(&mut bytes).expect("read npy entry");
    let npy = npyz::NpyFile::new(&bytes[..]).expect("npy header");
    let shape = npy.shape().to_vec();
    let dtype = npy.dtype();
    let data: Vec<f64> = match dtype.descr().trim_matches(|c| c == '\'' || c == '"') {
        "<f4" => npy
            .into_vec::<f32>()
            .expect("f32 data")
            .into_iter()
            .map(f64::from)
            .collect(),
        "<f8" => npy.into_vec::<f64>().expect("f64 data"),
        "<i8" => npy
            .into_vec::<i64>()
            .expect("i64 data")
            .into_iter()
            .map(|v| v as f64)
            .collect(),
        other => panic!("{name}: unexpected dtype {other}"),
    };
    (shape, data)
}

/// The same array as f32 (exact for float32 arrays).
pub fn npz_f32(path: &std::path::Path, name: &str) -> (Vec<u64>, Vec<f32>) {
    let (s, d) = npz_array(path, name);
    (s, d.into_iter().map(|v| v as f32).collect())
}

pub fn cache_dir(sub: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(sub);
    std::fs::create_dir_all(&d).expect("create cache dir");
    d
}
