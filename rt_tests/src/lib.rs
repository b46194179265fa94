//! Multi-process tests of the microkernel: schema round trips through shared memory between processes, supervisor
//! fault injection (kill -9), isolation of the control loop, and clean shutdown. Helpers shared by the tests live
//! here.

use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Directory of the workspace's built binaries (kino, control, sim, …) for the profile the tests were built with.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>
    exe.parent()
        .and_then(|p| p.parent())
        .expect("target directory")
        .to_path_buf()
}

/// Path of a workspace binary; panics with a clear message when it was not built.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.is_file(),
        "{} is missing: build the workspace first (cargo build --workspace)",
        p.display()
    );
    p
}

/// Writes `<dir>/launch.toml` for `kino up`: the kinematic plant and a non-real-time `control` on `root`, then
/// `extra` (more `[[process]]` tables) verbatim.
pub fn write_launch(dir: &std::path::Path, root: &str, extra: &str) -> PathBuf {
    let text = format!(
        r#"root = "{root}"
restart_backoff_ms = 50

[[process]]
name = "sim"
kind = "sim"

[[process]]
name = "control"
kind = "control"
args = ["--priority", "0", "--no-mlock"]
{extra}"#
    );
    let p = dir.join("launch.toml");
    std::fs::write(&p, text).expect("writing the launch file");
    p
}

/// Child processes of a test, stopped when it ends however it ends: SIGTERM (a clean shutdown that removes their
/// bus files), then SIGKILL after 5 s.
pub struct Children(pub Vec<std::process::Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = std::process::Command::new("kill")
                .args(["-TERM", &c.id().to_string()])
                .status();
        }
        for c in &mut self.0 {
            let deadline = Instant::now() + Duration::from_secs(5);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The task's physics on the bus, as the whole-body tests run it: `sim` (MuJoCo task scene with the 29-DoF G1,
/// lockstep, the box placed at `object` = x,y,z,yaw, the robot at the origin) and `control --wbc` (lockstep,
/// not real-time, the sim-to-sim control configuration) with `control_args` added.
pub fn spawn_task_physics(
    root: &str,
    object: &str,
    control_args: &[std::ffi::OsString],
) -> Children {
    spawn_task_physics_with(root, object, &[], control_args)
}

/// [`spawn_task_physics`] with `sim_args` added to the backend's (`--sensing robot`).
pub fn spawn_task_physics_with(
    root: &str,
    object: &str,
    sim_args: &[&str],
    control_args: &[std::ffi::OsString],
) -> Children {
    let ws = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let sim = std::process::Command::new(bin("sim"))
        .args(["--root", root, "--backend", "mujoco", "--lockstep"])
        .args(sim_args)
        .arg("--scene")
        .arg(format!("{ws}/runtime/sim_mujoco/scenes/g1_box_bucket.xml"))
        .arg("--robot")
        .arg(kino_rt::shared_dir().join("robots/g1/g1_mjlab_nomesh.xml"))
        .args(["--object", object, "--start", "0,0,0"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("starting sim");
    let control = std::process::Command::new(bin("control"))
        .args([
            "--root",
            root,
            "--lockstep",
            "--priority",
            "0",
            "--no-mlock",
            "--wbc",
        ])
        .arg("--config")
        .arg(format!("{ws}/runtime/sim_mujoco/scenes/control_sim.toml"))
        .args(control_args)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("starting control");
    Children(vec![sim, control])
}

/// A bus root no other test or run uses.
pub fn unique_root(tag: &str) -> String {
    format!(
        "t-{tag}-{}-{}",
        std::process::id(),
        kino_rt::now_ns() % 1_000_000_000
    )
}

/// Polls `f` until it returns Some or `timeout` passes.
pub fn wait_until<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if t0.elapsed() > timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The iceoryx2 files of a bus root currently in /dev/shm and the temp directory.
pub fn shm_files_of(root: &str) -> Vec<String> {
    let prefix = kino_bus::shm_prefix(root);
    let mut found = Vec::new();
    for dir in ["/dev/shm".into(), std::env::temp_dir().join("iceoryx2")] {
        walk(&dir, &prefix, &mut found);
    }
    found
}

fn walk(dir: &std::path::Path, prefix: &str, out: &mut Vec<String>) {
    let Ok(d) = std::fs::read_dir(dir) else {
        return;
    };
    for e in d.filter_map(|e| e.ok()) {
        let p = e.path();
        if p.is_dir() {
            walk(&p, prefix, out);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(p.display().to_string());
        }
    }
}

/// The iceoryx2 shared-memory files currently in /dev/shm.
pub fn shm_files() -> std::collections::BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("iox2_"))
                .collect()
        })
        .unwrap_or_default()
}
