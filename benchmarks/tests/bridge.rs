//! `kino bench bridge`: LowState → LowCmd through the G1 bridge and control on loopback DDS (moved from the
//! bridge's end-to-end tests).
use std::path::PathBuf;

/// The `control` binary: $KINO_CONTROL_BIN, or the workspace's build next to this test's target directory.
fn control_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("KINO_CONTROL_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("test executable path");
    let p = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target directory")
        .join("control");
    assert!(
        p.exists(),
        "the control binary is not at {}: build the workspace or set KINO_CONTROL_BIN",
        p.display()
    );
    p
}

#[test]
fn the_bridge_benchmark_reports_both_round_trips_and_only_valid_commands() {
    let report = kino_benchmarks::bridge::run(&kino_benchmarks::bridge::BenchOptions {
        seconds: 4.0,
        control_bin: Some(control_bin()),
    })
    .expect("benchmark ran");
    println!("bench report: {report}");
    for phase in ["dds_only", "through_bridge"] {
        let p = &report[phase];
        assert!(p["samples"].as_u64().unwrap() > 200, "{phase}: {report}");
        let (p50, p99, max) = (
            p["p50_us"].as_f64().unwrap(),
            p["p99_us"].as_f64().unwrap(),
            p["max_us"].as_f64().unwrap(),
        );
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{phase}: {report}");
    }
    assert!(report["added_p99_us"].as_f64().is_some());
    assert!(
        report["commands_crc_ok"].as_u64().unwrap() > 400,
        "{report}"
    );
    assert_eq!(report["commands_crc_bad"].as_u64(), Some(0), "{report}");
    assert_eq!(report["field_errors"].as_u64(), Some(0), "{report}");
    assert!(
        report["bridge"]["commands_forwarded"].as_u64().unwrap() > 0,
        "control's commands went through: {report}"
    );
}
