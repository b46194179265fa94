//! `kino chaos` on the kinematic plant: tasks run while non-control processes are killed with SIGKILL at random
//! intervals; every task still completes, the backend refuses no command, the loop allocates nothing, and a
//! restarted executive resumed its task from the journal (the journal shows it); with a VLM planning through the
//! gateway (a local test server as the model), killing the gateway costs neither the task nor the VLM plan.

use std::path::PathBuf;
use std::process::Command;

fn kino() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_kino"))
}

/// Runs `kino --json chaos ARGS --out-dir <tmp>/TAG` and returns its report and the output directory.
fn chaos(tag: &str, args: &[&str]) -> (serde_json::Value, PathBuf) {
    let out = std::env::temp_dir().join(format!("kino-chaos-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(kino())
        .args(["--json", "chaos"])
        .args(args)
        .arg("--out-dir")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "kino chaos failed: {}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    (serde_json::from_str(&stdout).unwrap(), out)
}

#[test]
fn tasks_survive_twenty_kills_of_their_planning_processes_and_resume_from_the_journal() {
    let (r, out) = chaos("kill", &["--tasks", "3", "--kills", "20", "--seed", "5"]);
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k} in {r}"));
    assert_eq!(n("tasks"), 3);
    assert!(n("kills_total") >= 20, "{r}");
    assert_eq!(n("tasks_completed"), 3, "every task completes: {r}");
    assert_eq!(n("invalid_commands"), 0, "{r}");
    assert!(n("resumed_mid_task") >= 1, "{r}");
    assert_eq!(
        r["loop"]["chaos"]["loop_allocations"].as_u64(),
        Some(0),
        "{r}"
    );
    assert!(r["loop"]["chaos"]["ticks"].as_u64().unwrap() > 1000, "{r}");
    let runs = r["runs"].as_array().unwrap();
    for run in runs {
        // Measured by the backend (its report), not assumed.
        assert_eq!(run["invalid_commands"].as_u64(), Some(0), "{run}");
    }
    // The journal of a resumed run records the resumption.
    let resumed = runs
        .iter()
        .find(|x| x["resumes"].as_u64() > Some(0))
        .unwrap();
    let journal = PathBuf::from(resumed["run_dir"].as_str().unwrap()).join("executive.journal");
    let text = std::fs::read_to_string(&journal).unwrap();
    assert!(
        text.lines().any(|l| l.contains("\"event\":\"resumed\"")),
        "{}: {text}",
        journal.display()
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn tasks_planned_by_a_vlm_survive_kills_of_the_vlm_gateway_without_falling_back() {
    let (r, out) = chaos(
        "vlm",
        &[
            "--vlm-mock",
            "--tasks",
            "2",
            "--kills",
            "12",
            "--seed",
            "3",
            "--no-baseline",
        ],
    );
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k} in {r}"));
    assert!(
        r["planner"]
            .as_str()
            .unwrap()
            .starts_with("ollama:http://127.0.0.1:"),
        "{r}"
    );
    // Seed 3 picks the gateway twice among its 12 kills (the killer's choices repeat for a seed).
    assert!(r["kills"]["vlm_gateway"].as_u64() >= Some(1), "{r}");
    assert_eq!(n("tasks_completed"), 2, "every task completes: {r}");
    assert_eq!(n("invalid_commands"), 0, "{r}");
    // A killed gateway is back within the executive's grace period and gets the lost request again: the VLM
    // plans the whole task.
    assert_eq!(n("runs_with_fallback"), 0, "{r}");
    assert_eq!(
        r["loop"]["chaos"]["loop_allocations"].as_u64(),
        Some(0),
        "{r}"
    );
    std::fs::remove_dir_all(&out).unwrap();
}
