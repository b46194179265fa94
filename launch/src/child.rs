//! The one child-process launcher: every process the supervisor, the demo, the benchmarks and the multi-process
//! tests start goes through [`Launch::spawn`] and is stopped through [`terminate`] / [`stop_all`].

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::kill;
pub use nix::sys::signal::Signal;
use nix::unistd::Pid;

use crate::spec::bin_dir;

/// Why a child could not be started or signalled.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    #[error("{} not found next to the executable (build the workspace: cargo build --release)", .0.display())]
    NotBuilt(PathBuf),
    #[error("starting {name} ({}): {source}", binary.display())]
    Spawn {
        name: String,
        binary: PathBuf,
        source: std::io::Error,
    },
    #[error("opening the log {}: {source}", path.display())]
    Log {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("signalling pid {pid}: {source}")]
    Signal { pid: u32, source: nix::Error },
}

/// Where a child's stdout and stderr go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// The parent's.
    Inherit,
    /// Discarded.
    Null,
    /// Appended to this file (both streams).
    Log(PathBuf),
    /// stdout piped to the parent, stderr discarded.
    PipedStdout,
}

/// One process to start: binary, arguments, bus root, CPU set, nice value, output.
#[derive(Debug, Clone)]
pub struct Launch {
    pub name: String,
    pub binary: PathBuf,
    /// `--root ROOT` goes before the arguments when set.
    pub root: Option<String>,
    pub args: Vec<String>,
    pub cpus: Vec<usize>,
    pub nice: i32,
    pub output: Output,
    /// The child gets SIGTERM when the thread that started it ends (`PR_SET_PDEATHSIG`): a supervisor killed with
    /// SIGKILL, or crashed, leaves no process behind (a `kino eval` stopped from outside left `control`, `retarget`
    /// and `path_planner` running for an hour, one of them at 21 % of a CPU). Only for children started from a
    /// thread that outlives them (the supervisor's loop, the caller's thread).
    pub stop_with_parent: bool,
}

impl Launch {
    /// `binary ARGS` with inherited output, no root, no CPU set.
    pub fn new(binary: impl Into<PathBuf>) -> Self {
        let binary = binary.into();
        Self {
            name: binary
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            binary,
            root: None,
            args: Vec::new(),
            cpus: Vec::new(),
            nice: 0,
            output: Output::Inherit,
            stop_with_parent: false,
        }
    }

    /// See [`Launch::stop_with_parent`].
    pub fn stop_with_parent(mut self) -> Self {
        self.stop_with_parent = true;
        self
    }

    /// The project binary `name` next to the running executable.
    pub fn project(name: &str) -> Result<Self, ChildError> {
        Ok(Self::new(project_bin(name)?))
    }

    pub fn root(mut self, root: &str) -> Self {
        self.root = Some(root.into());
        self
    }

    pub fn arg(mut self, a: impl AsRef<std::ffi::OsStr>) -> Self {
        self.args.push(a.as_ref().to_string_lossy().into_owned());
        self
    }

    pub fn args<I, S>(mut self, args: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: AsRef<std::ffi::OsStr>,
    {
        self.args.extend(
            args.into_iter()
                .map(|a| a.as_ref().to_string_lossy().into_owned()),
        );
        self
    }

    pub fn output(mut self, o: Output) -> Self {
        self.output = o;
        self
    }

    /// Discards the child's output (benchmark processes).
    pub fn quiet(self) -> Self {
        self.output(Output::Null)
    }

    /// Starts the process: stdin closed, CPU set and nice value applied between fork and exec.
    pub fn spawn(&self) -> Result<Child, ChildError> {
        let mut cmd = Command::new(&self.binary);
        if let Some(r) = &self.root {
            cmd.arg("--root").arg(r);
        }
        cmd.args(&self.args).stdin(Stdio::null());
        match &self.output {
            Output::Inherit => {}
            Output::Null => {
                cmd.stdout(Stdio::null()).stderr(Stdio::null());
            }
            Output::PipedStdout => {
                cmd.stdout(Stdio::piped()).stderr(Stdio::null());
            }
            Output::Log(path) => {
                let log_err = |source| ChildError::Log {
                    path: path.clone(),
                    source,
                };
                let f = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(path)
                    .map_err(log_err)?;
                cmd.stderr(f.try_clone().map_err(log_err)?).stdout(f);
            }
        }
        let mut set = nix::sched::CpuSet::new();
        for &c in &self.cpus {
            // A CPU beyond the set's capacity is refused by the plan's validation first.
            let _ = set.set(c);
        }
        let pin = !self.cpus.is_empty();
        let nice = self.nice;
        let parent = self.stop_with_parent.then(std::process::id);
        // SAFETY: the closure runs between fork and exec and only makes async-signal-safe system calls
        // (sched_setaffinity, setpriority, prctl, getppid) on data prepared before the fork; it allocates nothing.
        unsafe {
            cmd.pre_exec(move || {
                if pin {
                    let _ = nix::sched::sched_setaffinity(Pid::from_raw(0), &set);
                }
                if nice != 0 {
                    libc::setpriority(libc::PRIO_PROCESS, 0, nice);
                }
                if let Some(p) = parent {
                    stop_with_parent(p)?;
                }
                Ok(())
            });
        }
        cmd.spawn().map_err(|source| ChildError::Spawn {
            name: self.name.clone(),
            binary: self.binary.clone(),
            source,
        })
    }
}

/// Between fork and exec: SIGTERM to this process when its parent's thread ends; refuses to start when the parent
/// (`parent`, its pid before the fork) is already gone, since the signal would then never come.
///
/// # Safety
/// Only between fork and exec of the child (async-signal-safe calls only).
pub unsafe fn stop_with_parent(parent: u32) -> std::io::Result<()> {
    // SAFETY: prctl(PR_SET_PDEATHSIG) and getppid are async-signal-safe and take no pointers.
    unsafe {
        if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if libc::getppid() as u32 != parent {
            return Err(std::io::Error::other(
                "the parent exited before the child started",
            ));
        }
    }
    Ok(())
}

/// The project binary `name` next to the running executable, or why not.
pub fn project_bin(name: &str) -> Result<PathBuf, ChildError> {
    let p = bin_dir().join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(ChildError::NotBuilt(p))
    }
}

/// Sends `sig` to the process `pid`.
pub fn signal(pid: u32, sig: Signal) -> Result<(), ChildError> {
    kill(Pid::from_raw(pid as i32), sig).map_err(|source| ChildError::Signal { pid, source })
}

/// Asks a child to stop (SIGTERM); a child that already exited is not an error.
pub fn terminate(child: &Child) {
    let _ = signal(child.id(), Signal::SIGTERM);
}

/// SIGTERM to every child, then waits for each.
pub fn stop_all(children: &mut [&mut Child]) {
    for c in children.iter() {
        terminate(c);
    }
    for c in children.iter_mut() {
        let _ = c.wait();
    }
}

/// SIGTERM, then SIGKILL for a child still running at `deadline`. Returns whether it had to be killed.
pub fn stop_by(child: &mut Child, deadline: Instant) -> bool {
    loop {
        match child.try_wait() {
            Ok(Some(_)) => return false,
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return true;
            }
        }
    }
}

/// A bus root no other run of this machine uses (process id and clock).
pub fn unique_root(prefix: &str) -> String {
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        kino_rt::now_ns() % 1_000_000
    )
}

/// A scratch directory for one run on `root` (created).
pub fn scratch_dir(tag: &str, root: &str) -> std::io::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("kino-{tag}-{root}"));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// Whether `path` names an existing file (a convenience for optional binaries such as the recorder).
pub fn is_built(name: &str) -> bool {
    Path::new(&bin_dir().join(name)).is_file()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_runs_with_its_root_and_arguments_and_stops_on_sigterm() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = std::env::temp_dir();
        let out = tmp.join(format!("kino-child-{}.txt", std::process::id()));
        let script = tmp.join(format!("kino-child-{}.sh", std::process::id()));
        let text = format!(
            "#!/bin/sh\necho \"$@\" > {}\nexec sleep 30\n",
            out.display()
        );
        std::fs::write(&script, text).unwrap();
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
        let mut c = Launch::new(&script)
            .root("r1")
            .arg("x")
            .quiet()
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while std::fs::read_to_string(&out).map_or(true, |s| s.is_empty()) {
            assert!(t0.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(10));
        }
        // The root goes before the arguments.
        assert_eq!(std::fs::read_to_string(&out).unwrap().trim(), "--root r1 x");
        terminate(&c);
        let status = c.wait().unwrap();
        assert!(!status.success(), "a SIGTERMed sleep does not exit 0");
        let _ = std::fs::remove_file(&out);
        let _ = std::fs::remove_file(&script);
    }

    #[test]
    fn a_child_started_to_stop_with_its_parent_gets_sigterm_when_the_starting_thread_ends_and_others_do_not(
    ) {
        use std::os::unix::process::ExitStatusExt;
        let start = |with_parent: bool| {
            std::thread::spawn(move || {
                let l = Launch::new("sleep").arg("30").quiet();
                let l = if with_parent { l.stop_with_parent() } else { l };
                l.spawn().unwrap()
            })
            .join()
            .unwrap()
        };
        let (mut bound, mut free) = (start(true), start(false));
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = bound.try_wait().unwrap() {
                break s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "still running after its thread ended"
            );
            std::thread::sleep(Duration::from_millis(10));
        };
        assert_eq!(status.signal(), Some(libc::SIGTERM), "{status:?}");
        assert!(
            free.try_wait().unwrap().is_none(),
            "a child not bound to its parent runs on"
        );
        terminate(&free);
        let _ = free.wait();
    }

    #[test]
    fn a_missing_project_binary_is_reported_with_its_path() {
        let e = project_bin("no-such-kino-binary").unwrap_err();
        assert!(e.to_string().contains("no-such-kino-binary"), "{e}");
    }

    #[test]
    fn unique_roots_differ_between_calls() {
        let a = unique_root("t");
        std::thread::sleep(Duration::from_micros(10));
        assert_ne!(a, unique_root("t"));
        assert!(ipc_schemas::validate_root(&a).is_ok());
    }
}
