//! `kino up` under fault injection: a non-control process killed with kill -9 is restarted while the control loop's
//! tick count keeps rising without a gap; bad launch files are refused naming the problem; shutdown leaves no
//! shared memory behind.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ipc_schemas::{source, ControlStatus};
use kino_bus::Bus;
use rt_tests::{bin, shm_files_of, unique_root, wait_until};

/// The plant and control, plus a fault helper that is restarted when killed, plus `extra`.
fn write_launch(dir: &Path, root: &str, extra: &str) -> std::path::PathBuf {
    let churn = format!(
        r#"
[[process]]
name = "churn"
kind = "custom"
binary = "{kino}"
args = ["fault-helper", "--root", "{root}", "churn"]
pass_root = false
{extra}"#,
        kino = bin("kino").display()
    );
    rt_tests::write_launch(dir, root, &churn)
}

fn state(path: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

fn pid_of(path: &Path, name: &str) -> Option<u32> {
    let s = state(path)?;
    s.as_array()?.iter().find(|p| p["name"] == name)?["pid"]
        .as_u64()
        .map(|p| p as u32)
}

fn start_up(launch: &Path, state_file: &Path, seconds: u32) -> Child {
    Command::new(bin("kino"))
        .args(["up"])
        .arg(launch)
        .args(["--seconds", &seconds.to_string(), "--state-file"])
        .arg(state_file)
        // `kino up` records by default: into the test's scratch directory, not the working directory.
        .arg("--run-dir")
        .arg(state_file.with_extension("run"))
        .stdin(Stdio::null())
        .spawn()
        .unwrap()
}

fn kill9(pid: u32) {
    use kino_launch::child::{signal, Signal};
    signal(pid, Signal::SIGKILL).expect("kill -9");
}

#[test]
fn killing_non_control_processes_is_survived_and_the_loop_never_stops_ticking() {
    let root = unique_root("up-kill");
    let dir = std::env::temp_dir().join(&root);
    std::fs::create_dir_all(&dir).unwrap();
    let launch = write_launch(&dir, &root, "");
    let state_file = dir.join("state.json");
    let mut up = start_up(&launch, &state_file, 12);

    let observer = Bus::new(&root, "observer", source::TEST).unwrap();
    let mut status = observer.subscriber::<ControlStatus>().unwrap();
    let first = wait_until(Duration::from_secs(10), || {
        status.poll();
        status.latest().copied().filter(|s| s.ticks > 0)
    })
    .expect("control status never arrived");
    let mut last_ticks = first.ticks;
    let mut last_time = Instant::now();

    for victim in ["churn", "sim", "churn"] {
        let pid = wait_until(Duration::from_secs(5), || pid_of(&state_file, victim)).expect("pid");
        kill9(pid);
        // Restarted with a new pid.
        let new_pid = wait_until(Duration::from_secs(5), || {
            pid_of(&state_file, victim).filter(|p| *p != pid)
        });
        assert!(new_pid.is_some(), "{victim} was not restarted");
        // Meanwhile the loop kept ticking at its rate: status ticks rise in step with wall time.
        for _ in 0..40 {
            std::thread::sleep(Duration::from_millis(25));
            status.poll();
            let s = *status.latest().unwrap();
            assert!(s.ticks >= last_ticks, "tick count went backwards");
            let dt = last_time.elapsed().as_secs_f64();
            let expected = dt * 500.0;
            // The status is published at 50 Hz (every 10 ticks); allow for that and for host stalls. Windows of
            // 0.8 s: a loop blocked by a dead process stops outright, while one 100 ms host stall of control's vCPU
            // (seen on this VM) takes an eighth of a window, not half of a 0.2 s one.
            if dt > 0.8 {
                assert!(
                    (s.ticks - last_ticks) as f64 > 0.5 * expected,
                    "loop stalled: {} ticks in {dt:.3} s",
                    s.ticks - last_ticks
                );
                last_ticks = s.ticks;
                last_time = Instant::now();
            }
        }
    }
    status.poll();
    let s = *status.latest().unwrap();
    assert_eq!(s.loop_allocations, 0);
    drop(status);
    drop(observer);
    let exit = up.wait().unwrap();
    assert!(exit.success(), "kino up exited with {exit}");
    let st = state(&state_file).unwrap();
    let churn = st
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "churn")
        .unwrap()
        .clone();
    assert!(churn["restarts"].as_u64().unwrap() >= 2, "{churn}");
    // Nothing of this run is left in shared memory.
    // The observing test process itself keeps one iceoryx2 process-global management segment for the root's
    // prefix (`*.global_mgmt`) until it exits; everything the run's processes created must be gone.
    let of_run = |root: &str| -> Vec<String> {
        shm_files_of(root)
            .into_iter()
            .filter(|f| !f.ends_with(".global_mgmt"))
            .collect()
    };
    let leaked = wait_until(Duration::from_secs(3), || {
        of_run(&root).is_empty().then_some(())
    })
    .map(|_| Vec::new())
    .unwrap_or_else(|| of_run(&root));
    assert!(
        leaked.is_empty(),
        "shared memory of the run left behind: {leaked:?}"
    );
}

#[test]
fn a_dead_control_process_is_not_restarted_and_the_backend_is_commanded_to_damping() {
    let root = unique_root("up-control");
    let dir = std::env::temp_dir().join(&root);
    std::fs::create_dir_all(&dir).unwrap();
    let launch = write_launch(&dir, &root, "");
    let state_file = dir.join("state.json");
    let mut up = start_up(&launch, &state_file, 6);
    let observer = Bus::new(&root, "observer", source::TEST).unwrap();
    let mut rs = observer.subscriber::<ipc_schemas::RobotState>().unwrap();
    let mut status = observer.subscriber::<ControlStatus>().unwrap();
    wait_until(Duration::from_secs(10), || {
        status.poll();
        status.latest().filter(|s| s.ticks > 100).copied()
    })
    .expect("control never ran");
    let pid = pid_of(&state_file, "control").unwrap();
    kill9(pid);
    let damped = wait_until(Duration::from_secs(3), || {
        rs.poll();
        rs.latest()
            .filter(|s| s.flags & ipc_schemas::state_flags::BACKEND_DAMPING != 0)
            .copied()
    });
    assert!(
        damped.is_some(),
        "the backend did not go to damping after control died"
    );
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        pid_of(&state_file, "control"),
        None,
        "control must not be restarted silently"
    );
    drop(rs);
    drop(status);
    drop(observer);
    up.wait().unwrap();
}

fn refused(launch_text: &str) -> String {
    let root = unique_root("up-bad");
    let dir = std::env::temp_dir().join(&root);
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.toml");
    std::fs::write(&p, launch_text.replace("ROOT", &root)).unwrap();
    let out = Command::new(bin("kino"))
        .args(["up", "--check"])
        .arg(&p)
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "a bad launch file was accepted: {launch_text}"
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_launch_files_are_refused_at_start_up_naming_the_problem() {
    let e = refused("root = \"ROOT\"\n[[process]]\nname = \"x\"\nkind = \"teleporter\"\n");
    // The kind is an enum: the parser names the value, its line and the kinds there are.
    assert!(
        e.contains("`teleporter`") && e.contains("expected one of") && e.contains("line 4"),
        "{e}"
    );
    let e = refused("root = \"ROOT\"\n[[process]]\nname = \"x\"\nkind = \"custom\"\nbinary = \"/nonexistent/bin\"\n");
    assert!(e.contains("/nonexistent/bin does not exist"), "{e}");
    let e = refused(
        "root = \"ROOT\"\n[bus.joint_command]\nsafe_overflow = false\nhistory = 1\nbuffer = 1\nmax_publishers = 1\nmax_subscribers = 4\nmax_nodes = 8\n",
    );
    assert!(
        e.contains("joint_command") && e.contains("block the control loop"),
        "{e}"
    );
    let e = refused("root = \"ROOT\"\n[bus.teleport]\nsafe_overflow = true\nhistory = 1\nbuffer = 1\nmax_publishers = 1\nmax_subscribers = 4\nmax_nodes = 8\n");
    assert!(e.contains("unknown topic"), "{e}");
    let e = refused("root = \"bad root!\"\n");
    assert!(e.contains("bus root"), "{e}");
}
