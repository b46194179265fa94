//! The supervisor (`kino up`): pre-creates every bus service, starts the processes of a [`Plan`], sweeps dead
//! iceoryx2 nodes, restarts crashed services with exponential backoff and a restart budget, and shuts everything
//! down on SIGINT/SIGTERM. The `control` process is never restarted silently: when it dies the supervisor commands
//! the backend to damping and reports it. The decisions are pure functions ([`decide_exit`], [`backoff_ms`]).

use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ipc_schemas::{source, ControlMode, SafetyOverride, Text};
use kino_bus::{Bus, BusError, ServiceSet};

use crate::child::{self, Launch, Output};
use crate::spec::{LaunchFile, Plan, ProcessKind, ProcessSpec};

/// Options of a supervisor run.
#[derive(Debug, Clone, Default)]
pub struct UpOptions {
    /// Stop after this long (tests, demos).
    pub seconds: Option<f64>,
    /// Write the process table (names, pids, restarts) as JSON here whenever it changes.
    pub state_file: Option<PathBuf>,
    /// Directory for the processes' stderr logs (None: inherit).
    pub log_dir: Option<PathBuf>,
    /// Processes whose output is not redirected to the log directory (the operator watches them).
    pub inherit_output: Vec<String>,
    /// End the run when this process exits (a task runner such as the executive); it is not restarted.
    pub exit_with: Option<String>,
}

/// Why a supervisor run could not start.
#[derive(Debug, thiserror::Error)]
pub enum SuperviseError {
    #[error("opening the supervisor's bus: {0}")]
    Bus(#[from] BusError),
    #[error("pre-creating the bus services: {0}")]
    Services(BusError),
    #[error("creating {}: {source}", path.display())]
    LogDir {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// What to do when a supervised process has exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitDecision {
    /// It was the task runner (`exit_with`): end the run.
    EndRun,
    /// It was `control`: command the backend to damping, keep the override fresh, never restart it.
    ControlDied,
    /// Restart it after this many milliseconds.
    Restart { after_ms: u64 },
    /// Not restarted (restart off or budget used up).
    GiveUp,
}

/// The backoff before restart number `restarts + 1`: doubling from the base, at most 5 s.
pub fn backoff_ms(base_ms: u64, restarts: u32) -> u64 {
    base_ms.saturating_mul(1 << restarts.min(5)).min(5000)
}

/// The supervisor's decision for a process that exited after `restarts` restarts. `killed`: it ended by a signal
/// (SIGKILL, a crash) rather than by exiting; a task runner that was killed did not finish its task, so it is
/// restarted like any other process (it resumes from its journal), and only its own exit ends the run.
pub fn decide_exit(
    spec: &ProcessSpec,
    restarts: u32,
    file: &LaunchFile,
    exit_with: Option<&str>,
    killed: bool,
) -> ExitDecision {
    if exit_with == Some(spec.name.as_str()) && !(killed && spec.restart) {
        ExitDecision::EndRun
    } else if spec.kind == ProcessKind::Control {
        ExitDecision::ControlDied
    } else if spec.restart && restarts < file.restart_budget {
        ExitDecision::Restart {
            after_ms: backoff_ms(file.restart_backoff_ms, restarts),
        }
    } else {
        ExitDecision::GiveUp
    }
}

/// The override the supervisor publishes while control is dead.
pub fn damping_override() -> SafetyOverride {
    let mut o = SafetyOverride {
        mode: ControlMode::Damping as u32,
        ..Default::default()
    };
    o.reason = Text::new("control process died").unwrap_or_default();
    o
}

struct Running {
    spec: ProcessSpec,
    launch: Launch,
    child: Option<Child>,
    restarts: u32,
    next_start: Option<Instant>,
    gave_up: bool,
    last_exit: Option<String>,
}

/// One row of the state file.
#[derive(serde::Serialize)]
struct StateRow<'a> {
    name: &'a str,
    kind: ProcessKind,
    pid: Option<u32>,
    restarts: u32,
    gave_up: bool,
    last_exit: &'a Option<String>,
}

fn log(root: &str, msg: impl AsRef<str>) {
    eprintln!("kino up[{root}]: {}", msg.as_ref());
}

fn write_state(path: &Path, procs: &[Running]) {
    let table: Vec<_> = procs
        .iter()
        .map(|r| StateRow {
            name: &r.spec.name,
            kind: r.spec.kind,
            pid: r.child.as_ref().map(|c| c.id()),
            restarts: r.restarts,
            gave_up: r.gave_up,
            last_exit: &r.last_exit,
        })
        .collect();
    let tmp = path.with_extension("tmp");
    if std::fs::write(
        &tmp,
        serde_json::to_string_pretty(&table).unwrap_or_default(),
    )
    .is_ok()
    {
        let _ = std::fs::rename(&tmp, path);
    }
}

fn launch_of(spec: &ProcessSpec, binary: &Path, root: &str, opts: &UpOptions) -> Launch {
    let output = match &opts.log_dir {
        Some(dir) if !opts.inherit_output.contains(&spec.name) => {
            Output::Log(dir.join(format!("{}.log", spec.name)))
        }
        _ => Output::Inherit,
    };
    Launch {
        name: spec.name.clone(),
        binary: binary.to_path_buf(),
        root: spec.pass_root.then(|| root.to_string()),
        args: spec.args.clone(),
        cpus: spec.cpus.clone(),
        nice: spec.nice,
        output,
        // The loop that starts them runs until they are stopped: none outlives a supervisor that dies.
        stop_with_parent: true,
    }
}

/// Runs the plan until SIGINT/SIGTERM (or `opts.seconds`). Returns the number of unplanned process exits.
pub fn run(plan: &Plan, opts: &UpOptions) -> Result<u32, SuperviseError> {
    let root = plan.file.root.clone();
    let stop = kino_rt::signals::install_stop_handlers();
    let bus = Bus::with_qos(&root, "supervisor", source::SUPERVISOR, plan.qos.clone())?;
    let services = ServiceSet::create(&bus).map_err(SuperviseError::Services)?;
    log(
        &root,
        format!("pre-created {} services", services.names().len()),
    );
    let mut safety = bus.publisher::<SafetyOverride>()?;
    if let Some(d) = &opts.log_dir {
        kino_rt::paths::create_private_dir(d).map_err(|source| SuperviseError::LogDir {
            path: d.clone(),
            source,
        })?;
    }
    let mut procs: Vec<Running> = plan
        .file
        .process
        .iter()
        .zip(&plan.binaries)
        .map(|(s, b)| Running {
            spec: s.clone(),
            launch: launch_of(s, b, &root, opts),
            child: None,
            restarts: 0,
            next_start: Some(Instant::now()),
            gave_up: false,
            last_exit: None,
        })
        .collect();
    let t0 = Instant::now();
    let mut last_sweep = Instant::now();
    let mut unplanned = 0u32;
    let mut control_dead = false;
    let mut finished = false;
    while !finished {
        if stop.load(Ordering::Relaxed) {
            log(&root, "stop requested");
            break;
        }
        if opts
            .seconds
            .is_some_and(|s| t0.elapsed().as_secs_f64() >= s)
        {
            break;
        }
        let mut changed = false;
        for r in procs.iter_mut() {
            let exited = r.child.as_mut().and_then(|c| c.try_wait().ok().flatten());
            if let Some(status) = exited {
                let desc = format!("{status}");
                r.child = None;
                r.last_exit = Some(desc.clone());
                unplanned += 1;
                changed = true;
                let name = &r.spec.name;
                let killed = std::os::unix::process::ExitStatusExt::signal(&status).is_some();
                match decide_exit(
                    &r.spec,
                    r.restarts,
                    &plan.file,
                    opts.exit_with.as_deref(),
                    killed,
                ) {
                    ExitDecision::EndRun => {
                        log(&root, format!("{name} finished ({desc}); ending the run"));
                        r.gave_up = true;
                        unplanned -= 1;
                        finished = true;
                    }
                    ExitDecision::ControlDied => {
                        control_dead = true;
                        let _ = safety.publish(&damping_override());
                        log(
                            &root,
                            format!(
                                "CONTROL DIED ({desc}): commanded the backend to damping; control is not restarted \
                                 automatically — inspect, then restart the run"
                            ),
                        );
                        r.gave_up = true;
                    }
                    ExitDecision::Restart { after_ms } => {
                        log(
                            &root,
                            format!("{name} exited ({desc}); restarting in {after_ms} ms"),
                        );
                        r.next_start = Some(Instant::now() + Duration::from_millis(after_ms));
                    }
                    ExitDecision::GiveUp => {
                        log(
                            &root,
                            format!(
                                "{name} exited ({desc}); restart budget used up, not restarting"
                            ),
                        );
                        r.gave_up = true;
                    }
                }
            }
            let due = r.next_start.is_some_and(|at| Instant::now() >= at);
            if r.child.is_none() && !r.gave_up && due {
                // A dead predecessor's iceoryx2 resources go first, so the new process can open its ports.
                kino_bus::sweep_dead_nodes(&root);
                match r.launch.spawn() {
                    Ok(c) => {
                        log(&root, format!("started {} (pid {})", r.spec.name, c.id()));
                        if r.last_exit.is_some() {
                            r.restarts += 1;
                        }
                        r.child = Some(c);
                        r.next_start = None;
                    }
                    Err(e) => {
                        log(&root, e.to_string());
                        r.gave_up = true;
                    }
                }
                changed = true;
            }
        }
        if control_dead {
            // Keep the damping override fresh for the backend.
            let _ = safety.publish(&damping_override());
        }
        if last_sweep.elapsed() >= Duration::from_millis(plan.file.sweep_interval_ms) {
            let (cleaned, failed) = kino_bus::sweep_dead_nodes(&root);
            if cleaned + failed > 0 {
                log(
                    &root,
                    format!("swept {cleaned} dead node(s), {failed} failed"),
                );
            }
            last_sweep = Instant::now();
        }
        if changed {
            if let Some(p) = &opts.state_file {
                write_state(p, &procs);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    shutdown(&root, &mut procs);
    if let Some(p) = &opts.state_file {
        write_state(p, &procs);
    }
    drop(safety);
    drop(services);
    drop(bus);
    // Killed processes leave node files that only a sweep removes; repeat until a sweep finds nothing.
    for _ in 0..20 {
        let (cleaned, failed) = kino_bus::sweep_dead_nodes(&root);
        if cleaned + failed == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // Nothing of a finished run stays in /dev/shm (a killed process's ports, the root's node counter segment).
    match kino_bus::remove_root(&root) {
        Some(r) if r.files > 0 => log(
            &root,
            format!("removed {} leftover file(s) of the run", r.files),
        ),
        Some(_) => {}
        // A watcher of the run still holds a node: the last node of the root removes the files when it goes.
        None => {}
    }
    log(&root, "all processes stopped, services released");
    Ok(unplanned)
}

/// How long a process may take to stop after SIGTERM before it is killed. The recorder writes what it has queued,
/// the summary and the index before it exits: killed half-way, the run's figures (read from the recording) miss its
/// end — a `kino demo` on a loaded machine reported a robot that fell in its last seconds as standing.
fn stop_grace(kind: ProcessKind) -> Duration {
    match kind {
        ProcessKind::Recorder => Duration::from_secs(20),
        _ => Duration::from_secs(3),
    }
}

fn shutdown(root: &str, procs: &mut [Running]) {
    // Stop in reverse start order so consumers go before producers and the control loop before its backend.
    for r in procs.iter().rev() {
        if let Some(c) = &r.child {
            child::terminate(c);
        }
    }
    let t0 = Instant::now();
    for r in procs.iter_mut().rev() {
        if let Some(mut c) = r.child.take() {
            if child::stop_by(&mut c, t0 + stop_grace(r.spec.kind)) {
                log(
                    root,
                    format!("{} did not stop on SIGTERM; killed it", r.spec.name),
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file() -> LaunchFile {
        LaunchFile {
            restart_backoff_ms: 100,
            restart_budget: 3,
            ..LaunchFile::new("r")
        }
    }

    #[test]
    fn backoff_doubles_from_the_base_and_stops_at_five_seconds() {
        let b: Vec<u64> = (0..8).map(|n| backoff_ms(100, n)).collect();
        assert_eq!(b, vec![100, 200, 400, 800, 1600, 3200, 3200, 3200]);
        assert_eq!(backoff_ms(1000, 4), 5000);
        assert_eq!(backoff_ms(u64::MAX, 1), 5000);
    }

    #[test]
    fn a_crashed_service_is_restarted_until_its_budget_is_used_up() {
        let f = file();
        let s = ProcessSpec::new("retarget", ProcessKind::Retarget, vec![]);
        assert_eq!(
            decide_exit(&s, 0, &f, None, false),
            ExitDecision::Restart { after_ms: 100 }
        );
        assert_eq!(
            decide_exit(&s, 2, &f, None, false),
            ExitDecision::Restart { after_ms: 400 }
        );
        assert_eq!(decide_exit(&s, 3, &f, None, false), ExitDecision::GiveUp);
        let once = ProcessSpec {
            restart: false,
            ..s
        };
        assert_eq!(decide_exit(&once, 0, &f, None, false), ExitDecision::GiveUp);
    }

    #[test]
    fn control_is_never_restarted_and_its_death_commands_damping() {
        let f = file();
        let c = ProcessSpec::new("control", ProcessKind::Control, vec![]);
        for restarts in [0, 1, 10] {
            assert_eq!(
                decide_exit(&c, restarts, &f, None, false),
                ExitDecision::ControlDied
            );
        }
        let o = damping_override();
        assert_eq!(o.mode, ControlMode::Damping as u32);
        assert_eq!(o.reason.as_str(), Some("control process died"));
    }

    #[test]
    fn the_task_runner_exiting_ends_the_run_and_a_killed_one_is_restarted_to_resume() {
        let f = file();
        let e = ProcessSpec::new("executive", ProcessKind::Executive, vec![]);
        assert_eq!(
            decide_exit(&e, 0, &f, Some("executive"), false),
            ExitDecision::EndRun
        );
        // Killed before it finished: restarted (it resumes its task), unless it may not be restarted.
        assert_eq!(
            decide_exit(&e, 0, &f, Some("executive"), true),
            ExitDecision::Restart { after_ms: 100 }
        );
        let mut once = e.clone();
        once.restart = false;
        assert_eq!(
            decide_exit(&once, 0, &f, Some("executive"), true),
            ExitDecision::EndRun
        );
        assert_eq!(
            decide_exit(&e, 0, &f, Some("other"), false),
            ExitDecision::Restart { after_ms: 100 }
        );
    }

    #[test]
    fn logs_go_to_the_log_directory_except_for_watched_processes() {
        let opts = UpOptions {
            log_dir: Some("/tmp/logs".into()),
            inherit_output: vec!["executive".into()],
            ..Default::default()
        };
        let mut s = ProcessSpec::new("sim", ProcessKind::Sim, vec!["--x".into()]);
        let l = launch_of(&s, Path::new("/bin/sim"), "r", &opts);
        assert_eq!(l.output, Output::Log("/tmp/logs/sim.log".into()));
        assert_eq!(l.root.as_deref(), Some("r"));
        s.name = "executive".into();
        s.pass_root = false;
        let l = launch_of(&s, Path::new("/bin/executive"), "r", &opts);
        assert_eq!((l.output, l.root), (Output::Inherit, None));
    }
}
