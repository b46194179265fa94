//! The released walking LSTM, both ONNX variants, against the TorchScript reference trace (200 steps).
mod common;
use kino_policy::{compile, onnx::OnnxModel, CompileOptions};

fn run_trace(file: &str) -> (f32, f32) {
    let dir = common::walking_dir();
    let model = OnnxModel::load(&dir.join(file)).expect("load walking policy");
    let mut ex = compile(&model, CompileOptions::default()).expect("compile walking policy");
    let npz = dir.join("reference_trace.npz");
    let (_, obs) = common::npz_f32(&npz, "obs");
    let (_, act) = common::npz_f32(&npz, "action");
    let (_, h_out) = common::npz_f32(&npz, "h_out");
    let (_, c_out) = common::npz_f32(&npz, "c_out");
    let (i_obs, i_h, i_c) = (
        ex.input_index("obs").unwrap(),
        ex.input_index("h_in").unwrap(),
        ex.input_index("c_in").unwrap(),
    );
    let (o_a, o_h, o_c) = (
        ex.output_index("action").unwrap(),
        ex.output_index("h_out").unwrap(),
        ex.output_index("c_out").unwrap(),
    );
    let (mut worst_a, mut worst_s) = (0.0f32, 0.0f32);
    for k in 0..200 {
        ex.input_mut(i_obs)
            .copy_from_slice(&obs[k * 47..(k + 1) * 47]);
        ex.run();
        for (a, b) in ex.output(o_a).iter().zip(&act[k * 12..(k + 1) * 12]) {
            worst_a = worst_a.max((a - b).abs());
        }
        for (o, r) in [(o_h, &h_out), (o_c, &c_out)] {
            for (a, b) in ex.output(o).iter().zip(&r[k * 64..(k + 1) * 64]) {
                worst_s = worst_s.max((a - b).abs());
            }
        }
        ex.feed_back(o_h, i_h);
        ex.feed_back(o_c, i_c);
    }
    (worst_a, worst_s)
}

#[test]
fn the_lstm_op_export_reproduces_the_reference_actions_and_state_within_1e5() {
    let (a, s) = run_trace("g1_motion_lstm.onnx");
    assert!(a <= 1e-5 && s <= 1e-5, "action err {a}, state err {s}");
}

#[test]
fn the_primitive_op_cell_export_reproduces_the_reference_actions_and_state_within_1e5() {
    let (a, s) = run_trace("g1_motion_lstm_cell.onnx");
    assert!(a <= 1e-5 && s <= 1e-5, "action err {a}, state err {s}");
}
