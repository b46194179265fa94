//! Parity with onnxruntime (the venv's Python package) on the KINO-layout test policy and on random MLP / LSTM
//! graphs, through the same `--raw` convention `kino policy run` uses: max abs error ≤ 1e-5.
mod common;
use std::path::Path;

use kino_policy::runner::{read_csv, write_csv, RawRunner};
use kino_policy::CompileOptions;
use kino_policy_reference::reference::{generator_script, ort_run, python, run_python};
use kino_policy_reference::testpolicy::KinoTestPolicySpec;

/// Rows uniform in [-2, 2) from the workspace's seeded generator (PCG).
fn random_rows(n: usize, len: usize, seed: u64) -> Vec<Vec<f32>> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..len).map(|_| rng.random_range(-2.0f32..2.0)).collect())
        .collect()
}

/// Runs `model` in both runtimes on `steps` random rows; returns the max abs difference over all outputs.
fn compare(model: &Path, steps: usize, seed: u64) -> f32 {
    python().expect("the Python venv is required for parity tests: run tools/setup");
    let mut ours = RawRunner::load(model, CompileOptions::default()).expect("compile");
    let rows = random_rows(steps, ours.row_len(), seed);
    let dir = model.parent().unwrap();
    let stem = model.file_stem().unwrap().to_string_lossy().to_string();
    let (inp, out) = (
        dir.join(format!("{stem}.in.csv")),
        dir.join(format!("{stem}.ort.csv")),
    );
    write_csv(&inp, &[], &rows).unwrap();
    ort_run(model, &inp, &out).expect("onnxruntime run");
    let (header, theirs) = read_csv(&out).unwrap();
    assert_eq!(header.expect("ORT output has a header"), ours.header());
    let mine = ours.run_rows(&rows).unwrap();
    assert_eq!(mine.len(), theirs.len());
    let mut worst = 0.0f32;
    for (a, b) in mine.iter().zip(&theirs) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!(x.is_finite());
            worst = worst.max((x - y).abs());
        }
    }
    worst
}

fn random_graph(kind: &str, seed: u64) -> std::path::PathBuf {
    let path = common::cache_dir("ort_parity").join(format!("random_{kind}_{seed}.onnx"));
    let script = generator_script();
    let s = seed.to_string();
    run_python(&[
        script.as_os_str(),
        "random".as_ref(),
        "--kind".as_ref(),
        kind.as_ref(),
        "--seed".as_ref(),
        s.as_ref(),
        "--out".as_ref(),
        path.as_os_str(),
    ])
    .expect("generate random graph (needs the venv: run tools/setup)");
    path
}

#[test]
fn random_mlp_graphs_match_onnxruntime_within_1e5() {
    for seed in 0..2 {
        let err = compare(&random_graph("mlp", seed), 12, seed);
        assert!(err <= 1e-5, "seed {seed}: {err}");
    }
}

#[test]
fn random_lstm_op_graphs_match_onnxruntime_with_state_carried_within_1e5() {
    for seed in 0..2 {
        let err = compare(&random_graph("lstm", seed), 25, seed);
        assert!(err <= 1e-5, "seed {seed}: {err}");
    }
}

#[test]
fn random_primitive_lstm_cell_graphs_match_onnxruntime_within_1e5() {
    for seed in 0..2 {
        let err = compare(&random_graph("lstm_cell", seed), 25, seed);
        assert!(err <= 1e-5, "seed {seed}: {err}");
    }
}

#[test]
fn the_kino_layout_test_policy_matches_onnxruntime_within_1e5() {
    let spec = KinoTestPolicySpec::default();
    let model = spec
        .ensure(&common::cache_dir("ort_parity_kino"))
        .expect("generate KINO test policy (run tools/setup)");
    let err = compare(&model, 20, 7);
    assert!(err <= 1e-5, "{err}");
}

#[test]
fn both_walking_policy_exports_match_onnxruntime_within_1e5() {
    for f in ["g1_motion_lstm.onnx", "g1_motion_lstm_cell.onnx"] {
        let dir = common::cache_dir("ort_parity_walking");
        let local = dir.join(f);
        std::fs::copy(common::walking_dir().join(f), &local).unwrap();
        let err = compare(&local, 30, 3);
        assert!(err <= 1e-5, "{f}: {err}");
    }
}
