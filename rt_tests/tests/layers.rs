//! The crate graph runs in strict layers (docs/ARCHITECTURE.md, "Layers"): every workspace dependency edge points
//! down. Read from `cargo metadata`, so a new edge is checked the moment it is written in a Cargo.toml.
//!
//! The rule, for normal, build **and** dev-dependencies alike (a test that reaches up tests the wrong layer and
//! hides a cycle):
//! - an edge goes to a lower layer, or, inside the runtime layer and the orchestration layer, to a crate earlier in
//!   that layer's order (below); services never depend on each other;
//! - `rt_tests` is the system-test crate on top: it may depend on anything; its *library* (test helpers) depends
//!   on layers 0–1 only, which is why any crate's tests may take it as a dev-dependency;
//! - a workspace crate missing from the table fails the test, so every new crate gets a place.
//!
//! Two file rules ride along: no `bench.rs` in runtime or service crates (benchmarks live in `benchmarks/`), and
//! no file under `tools/kino/src` over 250 lines (the CLI parses, calls and prints).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// (crate, layer, rank inside the layer). Within a layer an edge may go from a higher rank to a lower one only;
/// crates of equal rank may not depend on each other.
const LAYERS: &[(&str, u32, u32)] = &[
    // 0: the vocabulary.
    ("ipc_schemas", 0, 0),
    // 1: real-time facilities, the bus, the plotting helper.
    ("kino_rt", 1, 0),
    ("kino_bus", 1, 0),
    ("kino_plot", 1, 0),
    // 2: runtime, in the order robot < keyframes < wbc < estimator < sim_mujoco < policy < policy_reference < sim
    // < control: the robot model, data on it, the whole-body controller, the base-state estimator (below every
    // backend and the loop, which feed it), the physics (whose tests drive that controller), the policy executor, its Python references (onnxruntime, the generated test policy, the holosoma lookup: beside
    // the executor, never linked by the loop), the backend processes with the in-process walk harness (physics +
    // policy), and the loop that drives a backend (whose tests run against the kinematic backend). The physics
    // sits below the policy, so it cannot come to depend on it again.
    ("kino_robot", 2, 0),
    // Perception (AprilTag detection, the tag registry) stands beside the robot model: it depends on no workspace
    // crate, and the benchmarks (layer 4) render the views it is measured on.
    ("kino_perception", 2, 0),
    ("kino_keyframes", 2, 1),
    ("kino_wbc", 2, 2),
    ("kino_estimator", 2, 3),
    ("kino_sim_mujoco", 2, 4),
    ("kino_policy", 2, 5),
    ("kino_policy_reference", 2, 6),
    ("kino_sim", 2, 7),
    ("kino_control", 2, 8),
    // The robot as Foxglove messages (FK frames, markers, URDF) for the recorder and the live view: it depends on
    // the robot model only, and sits last so that no runtime crate comes to depend on it.
    ("kino_viz", 2, 9),
    // 3: services, side by side: none depends on another.
    ("kino_retarget", 3, 0),
    ("kino_path_planner", 3, 0),
    ("kino_vlm_gateway", 3, 0),
    ("kino_executive", 3, 0),
    ("kino_recorder", 3, 0),
    ("kino_g1_bridge", 3, 0),
    ("kino_perception_service", 3, 0),
    ("kino_camera_service", 3, 0),
    ("kino_foxglove", 3, 0),
    // 4: orchestration, and the benchmarks that run through it.
    ("kino_launch", 4, 0),
    ("kino_benchmarks", 4, 1),
    // 5: the CLI.
    ("kino", 5, 0),
    // 6: system tests.
    ("rt_tests", 6, 0),
];

/// The highest layer `rt_tests`' library may depend on (so that it can be any crate's dev-dependency).
const RT_TESTS_LIBRARY_MAX_LAYER: u32 = 1;

const CLI_MAX_LINES: usize = 250;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("rt_tests sits in the workspace root")
        .to_path_buf()
}

/// Workspace packages and their workspace dependencies: name → [(dependency, kind)].
fn workspace_edges() -> BTreeMap<String, Vec<(String, String)>> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(workspace_root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata is JSON");
    let packages = meta["packages"].as_array().expect("packages");
    let names: Vec<&str> = packages
        .iter()
        .map(|p| p["name"].as_str().expect("name"))
        .collect();
    let mut edges = BTreeMap::new();
    for p in packages {
        let deps = p["dependencies"]
            .as_array()
            .expect("dependencies")
            .iter()
            .filter(|d| names.contains(&d["name"].as_str().unwrap_or("")))
            .map(|d| {
                (
                    d["name"].as_str().unwrap().to_string(),
                    d["kind"].as_str().unwrap_or("normal").to_string(),
                )
            })
            .collect();
        edges.insert(p["name"].as_str().unwrap().to_string(), deps);
    }
    edges
}

fn place(name: &str) -> Option<(u32, u32)> {
    LAYERS
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|&(_, l, r)| (l, r))
}

/// Why `from → to` (of `kind`) breaks the layering, or None when it points down.
fn violation(from: &str, to: &str, kind: &str) -> Option<String> {
    let (Some((fl, fr)), Some((tl, tr))) = (place(from), place(to)) else {
        return None; // unknown crates are reported separately
    };
    if to == "rt_tests" && kind == "dev" {
        return None; // its library sits on layers 0–1, checked below
    }
    if from == "rt_tests" && kind != "dev" && tl > RT_TESTS_LIBRARY_MAX_LAYER {
        return Some(format!(
            "{from} → {to} ({kind}): the rt_tests library may depend on layers 0–{RT_TESTS_LIBRARY_MAX_LAYER} only \
             (a test of rt_tests may take it as a dev-dependency)"
        ));
    }
    if from == "rt_tests" {
        return None;
    }
    let down = tl < fl || (tl == fl && tr < fr);
    (!down).then(|| {
        let how = if tl > fl { "up" } else { "sideways" };
        format!("{from} (layer {fl}) → {to} (layer {tl}) ({kind} dependency) runs {how}")
    })
}

#[test]
fn every_workspace_dependency_edge_runs_down_the_layers() {
    let edges = workspace_edges();
    let mut problems = Vec::new();
    for (from, deps) in &edges {
        if place(from).is_none() {
            problems.push(format!(
                "{from} has no layer: add it to LAYERS in rt_tests/tests/layers.rs and to docs/ARCHITECTURE.md"
            ));
        }
        for (to, kind) in deps {
            problems.extend(violation(from, to, kind));
        }
    }
    assert!(
        problems.is_empty(),
        "layer violations:\n  {}",
        problems.join("\n  ")
    );
}

#[test]
fn the_layer_rule_refuses_upward_and_sideways_edges_and_allows_downward_ones() {
    assert!(violation("kino_sim_mujoco", "kino_path_planner", "dev").is_some());
    assert!(violation("kino_vlm_gateway", "kino_executive", "normal").is_some());
    assert!(violation("kino_keyframes", "kino_retarget", "normal").is_some());
    assert!(violation("kino_robot", "kino_policy", "normal").is_some());
    assert!(violation("rt_tests", "kino_sim", "normal").is_some());
    assert!(violation("kino_control", "kino_policy", "normal").is_none());
    assert!(violation("kino_policy", "kino_policy_reference", "dev").is_some());
    assert!(violation("kino_sim_mujoco", "kino_policy", "normal").is_some());
    assert!(violation("kino_sim", "kino_policy", "normal").is_none());
    assert!(violation("kino_control", "kino_sim", "dev").is_none());
    assert!(violation("kino_estimator", "kino_sim_mujoco", "dev").is_some());
    assert!(violation("kino_sim", "kino_estimator", "normal").is_none());
    assert!(violation("kino_executive", "kino_keyframes", "normal").is_none());
    assert!(violation("kino", "rt_tests", "dev").is_none());
    assert!(violation("rt_tests", "kino_sim", "dev").is_none());
}

/// Every file named `name` below `dir`, skipping build output.
fn files_named(dir: &Path, name: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "target") {
                files_named(&p, name, out);
            }
        } else if p.file_name().is_some_and(|n| n == name) {
            out.push(p);
        }
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_runtime_or_service_crate_carries_a_bench_rs() {
    let root = workspace_root();
    let mut found = Vec::new();
    for dir in ["runtime", "services"] {
        files_named(&root.join(dir), "bench.rs", &mut found);
    }
    assert!(
        found.is_empty(),
        "benchmark harnesses belong in benchmarks/, found: {:?}",
        found
            .iter()
            .map(|p| p.strip_prefix(&root).unwrap_or(p))
            .collect::<Vec<_>>()
    );
}

#[test]
fn no_file_of_the_cli_is_longer_than_250_lines() {
    let root = workspace_root();
    let mut files = Vec::new();
    rust_files(&root.join("tools/kino/src"), &mut files);
    assert!(!files.is_empty(), "tools/kino/src has no Rust files");
    let long: Vec<String> = files
        .iter()
        .filter_map(|p| {
            let n = std::fs::read_to_string(p).ok()?.lines().count();
            (n > CLI_MAX_LINES).then(|| {
                format!(
                    "{} ({n} lines)",
                    p.strip_prefix(&root).unwrap_or(p).display()
                )
            })
        })
        .collect();
    assert!(
        long.is_empty(),
        "CLI files over {CLI_MAX_LINES} lines (move the work into kino_launch or kino_benchmarks): {long:?}"
    );
}
