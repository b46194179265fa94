//! The benchmark runs the reference problem for DLS, QP and mink and reports comparable figures.
// The robot crate's test helpers (paths to ../shared and the venv, a seeded RNG) serve these tests too.
#[path = "../../runtime/robot/tests/common/mod.rs"]
mod common;
use common::{python, shared};

#[test]
fn the_benchmark_reports_dls_qp_and_mink_with_errors_no_worse_than_minks() {
    let mjcf = shared().join("robots/g1/g1_mjlab_nomesh.xml");
    let r =
        kino_benchmarks::retarget::run(&python(), &mjcf, 5, 20).unwrap_or_else(|e| panic!("{e}"));
    let v = serde_json::to_value(&r).unwrap();
    eprintln!("{v}");
    for k in ["dls", "qp", "mink"] {
        for f in ["p50_ms", "p99_ms", "max_err_mm"] {
            assert!(
                v[k][f].as_f64().is_some_and(|x| x.is_finite() && x >= 0.0),
                "{k}.{f} = {}",
                v[k][f]
            );
        }
    }
    assert!(r.qp_within_limits);
    // mink's own report says its result stayed in the limits too and which errors it reached.
    assert_eq!(
        r.mink_details["within_limits"],
        serde_json::Value::Bool(true)
    );
    assert!(
        r.dls.max_err_mm <= r.mink.max_err_mm + 1e-3,
        "DLS {} mm vs mink {} mm",
        r.dls.max_err_mm,
        r.mink.max_err_mm
    );
    assert!(
        r.qp.max_err_mm <= r.mink.max_err_mm + 1e-3,
        "QP {} mm vs mink {} mm",
        r.qp.max_err_mm,
        r.mink.max_err_mm
    );
}
