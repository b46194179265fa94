//! The live Foxglove view in a plan: `kino up --foxglove`, `kino demo --foxglove` add a `foxglove_bridge`
//! process ([`with_foxglove`], [`bridge_process`]); `kino replay --foxglove` starts one beside the replay
//! ([`BridgeChild`]). The bridge reads the bus like the recorder; the loop never talks to it.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::Child;
use std::time::{Duration, Instant};

use crate::child::{self, ChildError, Launch, Output};
use crate::recording::control_cpus;
use crate::spec::{LaunchFile, ProcessKind, ProcessSpec};

/// The address served when `--foxglove` is given without one (the Foxglove app's default connection).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// The `foxglove_bridge` process serving `addr`, drawing `target` when given, at nice 19 on `cpus`.
pub fn bridge_process(addr: &str, target: Option<[f64; 2]>, cpus: Vec<usize>) -> ProcessSpec {
    let mut args = vec!["--bind".to_string(), addr.to_string()];
    if let Some([x, y]) = target {
        // One argument with `=`: a negative coordinate would read as a flag.
        args.push(format!("--target={x},{y}"));
    }
    ProcessSpec {
        cpus,
        nice: 19,
        ..ProcessSpec::new("foxglove", ProcessKind::Foxglove, args)
    }
}

/// Whether a process of the plan already serves Foxglove.
pub fn is_foxglove(p: &ProcessSpec) -> bool {
    p.kind == ProcessKind::Foxglove
        || p.binary
            .as_deref()
            .and_then(std::path::Path::file_name)
            .is_some_and(|n| n == "foxglove_bridge")
}

/// The CPUs of a machine of `ncpu` other than the control process's (all when control is not pinned).
pub fn off_control(file: &LaunchFile, ncpu: usize) -> Vec<usize> {
    let control = control_cpus(file);
    if control.is_empty() {
        vec![]
    } else {
        (0..ncpu).filter(|c| !control.contains(c)).collect()
    }
}

/// Adds a bridge serving `addr` to a launch file (first, so it is stopped last; off the control CPU; restarted
/// like any service: a viewer that crashed comes back), unless the file has one already.
pub fn with_foxglove(mut file: LaunchFile, addr: &str, ncpu: usize) -> LaunchFile {
    if file.process.iter().any(is_foxglove) {
        return file;
    }
    let mut p = bridge_process(addr, None, off_control(&file, ncpu));
    while file.process.iter().any(|q| q.name == p.name) {
        p.name.push('_');
    }
    file.process.insert(0, p);
    file
}

/// A bridge started on its own (beside `kino replay`).
pub struct BridgeChild {
    child: Child,
    /// `ws://HOST:PORT` clients connect to.
    pub url: String,
    stats: PathBuf,
}

impl BridgeChild {
    /// Starts the project's `foxglove_bridge` on `root` serving `addr` (port 0: any free port), on `cpus` (none:
    /// any); returns once it serves.
    pub fn start(root: &str, addr: &str, cpus: &[usize]) -> Result<BridgeChild, ChildError> {
        let stats =
            std::env::temp_dir().join(format!("kino-foxglove-{root}-{}.json", std::process::id()));
        let mut l = Launch::project("foxglove_bridge")?
            .root(root)
            .args(["--bind", addr, "--stats-json"])
            .arg(&stats)
            .output(Output::PipedStdout);
        if !cpus.is_empty() {
            let list: Vec<String> = cpus.iter().map(|c| c.to_string()).collect();
            l = l.arg("--cpus").arg(list.join(","));
        }
        let mut child = l.spawn()?;
        let mut line = String::new();
        if let Some(out) = child.stdout.as_mut() {
            let _ = BufReader::new(out).read_line(&mut line);
        }
        match line.trim().strip_prefix("serving ") {
            Some(url) => Ok(BridgeChild {
                child,
                url: url.to_string(),
                stats,
            }),
            None => {
                let status = child.wait();
                Err(ChildError::Spawn {
                    name: "foxglove_bridge".into(),
                    binary: child::project_bin("foxglove_bridge").unwrap_or_default(),
                    source: std::io::Error::other(format!(
                        "it did not start serving {addr} ({status:?}); is the address in use?"
                    )),
                })
            }
        }
    }

    /// The counters the bridge writes every second (`kino_foxglove::BridgeStats` as JSON), once written.
    pub fn stats(&self) -> Option<serde_json::Value> {
        std::fs::read(&self.stats)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
    }

    /// Clients connected now.
    pub fn clients(&self) -> u64 {
        self.stats()
            .and_then(|v| v["outbox"]["clients"].as_u64())
            .unwrap_or(0)
    }

    /// The address served (`HOST:PORT`).
    pub fn addr(&self) -> &str {
        self.url.trim_start_matches("ws://")
    }

    /// Waits up to `timeout` for a first client; whether one came.
    pub fn wait_for_client(&self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if self.clients() > 0 {
                return true;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        false
    }

    /// SIGTERM, then SIGKILL after 3 s.
    pub fn stop(mut self) {
        child::terminate(&self.child);
        child::stop_by(&mut self.child, Instant::now() + Duration::from_secs(3));
        let _ = std::fs::remove_file(&self.stats);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bridge_goes_first_off_the_control_cpu_once_and_serves_the_given_address() {
        let mut f = LaunchFile::new("r");
        f.process
            .push(ProcessSpec::new("foxglove", ProcessKind::Sim, vec![]));
        f.process.push(ProcessSpec::new(
            "control",
            ProcessKind::Control,
            vec!["--cpu".into(), "3".into()],
        ));
        let f = with_foxglove(f, "0.0.0.0:9000", 4);
        let b = &f.process[0];
        assert_eq!(b.name, "foxglove_", "the name is made unique");
        assert!(is_foxglove(b) && b.restart);
        assert_eq!((b.cpus.clone(), b.nice), (vec![0, 1, 2], 19));
        assert_eq!(b.args, ["--bind", "0.0.0.0:9000"]);
        let again = with_foxglove(f.clone(), DEFAULT_ADDR, 4);
        assert_eq!(again.process.len(), f.process.len(), "one bridge per plan");
        let p = bridge_process(DEFAULT_ADDR, Some([2.5, 1.0]), vec![]);
        assert_eq!(p.args, ["--bind", DEFAULT_ADDR, "--target=2.5,1"]);
        assert_eq!(ProcessKind::Foxglove.name(), "foxglove_bridge");
    }
}
