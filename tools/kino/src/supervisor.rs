//! `kino up`: the development supervisor. Reads a TOML launch file, pre-creates every bus service, starts the
//! processes (CPU sets, nice values), sweeps dead iceoryx2 nodes, restarts crashed services with exponential backoff
//! and a restart budget, and shuts everything down cleanly on SIGINT/SIGTERM. The `control` process is never
//! restarted silently: when it dies the supervisor commands the backend to damping and reports it.
//!
//! Production uses the systemd units in `tools/systemd/` instead, with the same binaries and arguments.

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_schemas::{source, ControlMode, SafetyOverride, Text, Topic};
use kino_bus::{Bus, Qos, QosTable, ServiceSet};

/// Process kinds the supervisor knows, and the binary each runs.
pub const KINDS: [&str; 8] = [
    "control",
    "sim",
    "retarget",
    "path_planner",
    "vlm_gateway",
    "executive",
    "recorder",
    "g1_bridge",
];

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Bus root of this run.
    pub root: String,
    #[serde(default = "default_backoff")]
    pub restart_backoff_ms: u64,
    #[serde(default = "default_budget")]
    pub restart_budget: u32,
    #[serde(default = "default_sweep")]
    pub sweep_interval_ms: u64,
    #[serde(default)]
    pub process: Vec<ProcessSpec>,
    /// QoS overrides per topic name (validated: loop topics must keep safe overflow).
    #[serde(default)]
    pub bus: BTreeMap<String, Qos>,
}

fn default_backoff() -> u64 {
    200
}
fn default_budget() -> u32 {
    10
}
fn default_sweep() -> u64 {
    500
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    pub name: String,
    /// One of [`KINDS`], or "custom" with `binary`.
    pub kind: String,
    #[serde(default)]
    pub binary: Option<PathBuf>,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub cpus: Vec<usize>,
    #[serde(default)]
    pub nice: i32,
    #[serde(default = "yes")]
    pub restart: bool,
    /// Pass `--root <root>` before the arguments (default true).
    #[serde(default = "yes")]
    pub pass_root: bool,
}

fn yes() -> bool {
    true
}

/// A validated launch plan: every binary resolved, QoS checked.
#[derive(Debug, Clone)]
pub struct Plan {
    pub file: LaunchFile,
    pub binaries: Vec<PathBuf>,
    pub qos: QosTable,
}

/// Directory of the running `kino` binary: the project's process binaries are built next to it.
pub fn bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

impl Plan {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading launch file {}", path.display()))?;
        let file: LaunchFile = toml::from_str(&text)
            .with_context(|| format!("launch file {} is not valid", path.display()))?;
        Self::validate(file).with_context(|| format!("launch file {} refused", path.display()))
    }

    pub fn validate(file: LaunchFile) -> Result<Self> {
        ipc_schemas::validate_root(&file.root).map_err(anyhow::Error::msg)?;
        let mut qos = QosTable::default();
        for (name, q) in &file.bus {
            let topic = Topic::from_name(name).with_context(|| {
                format!(
                    "[bus.{name}]: unknown topic (known: {})",
                    Topic::ALL.map(|t| t.name()).join(", ")
                )
            })?;
            qos.set(topic, *q);
        }
        qos.validate(&file.root)?;
        let mut names = std::collections::HashSet::new();
        let mut binaries = Vec::new();
        let dir = bin_dir();
        for p in &file.process {
            if !names.insert(p.name.clone()) {
                bail!("process {:?} is declared twice", p.name);
            }
            let bin = if p.kind == "custom" {
                p.binary.clone().with_context(|| {
                    format!("process {:?}: kind \"custom\" needs `binary`", p.name)
                })?
            } else if KINDS.contains(&p.kind.as_str()) {
                p.binary.clone().unwrap_or_else(|| dir.join(&p.kind))
            } else {
                bail!(
                    "process {:?}: unknown kind {:?} (known: {}, custom)",
                    p.name,
                    p.kind,
                    KINDS.join(", ")
                );
            };
            let resolved = if bin.components().count() == 1 && !bin.exists() {
                which(&bin).unwrap_or(bin.clone())
            } else {
                bin.clone()
            };
            if !resolved.is_file() {
                bail!(
                    "process {:?}: binary {} does not exist (build it with `cargo build`)",
                    p.name,
                    resolved.display()
                );
            }
            let ncpu = kino_rt::num_cpus();
            if let Some(c) = p.cpus.iter().find(|&&c| c >= ncpu) {
                bail!(
                    "process {:?}: cpu {c} does not exist (this machine has {ncpu})",
                    p.name
                );
            }
            binaries.push(resolved);
        }
        if file.process.iter().filter(|p| p.kind == "control").count() > 1 {
            bail!("only one control process may run per root");
        }
        Ok(Self {
            file,
            binaries,
            qos,
        })
    }
}

fn which(name: &Path) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(name))
        .find(|p| p.is_file())
}

struct Running {
    spec: ProcessSpec,
    binary: PathBuf,
    child: Option<Child>,
    restarts: u32,
    next_start: Option<Instant>,
    gave_up: bool,
    last_exit: Option<String>,
}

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

fn log(root: &str, msg: impl AsRef<str>) {
    eprintln!("kino up[{root}]: {}", msg.as_ref());
}

fn spawn(root: &str, r: &Running, log_dir: Option<&Path>, inherit: bool) -> Result<Child> {
    let mut cmd = Command::new(&r.binary);
    if r.spec.pass_root {
        cmd.arg("--root").arg(root);
    }
    cmd.args(&r.spec.args).stdin(Stdio::null());
    if let Some(dir) = log_dir.filter(|_| !inherit) {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(dir.join(format!("{}.log", r.spec.name)))
            .context("opening the process log")?;
        cmd.stderr(f.try_clone()?).stdout(f);
    }
    let cpus = r.spec.cpus.clone();
    let nice = r.spec.nice;
    // SAFETY: the closure runs between fork and exec and only makes async-signal-safe system calls
    // (sched_setaffinity, setpriority); it allocates nothing (the CPU list was cloned before the fork).
    unsafe {
        cmd.pre_exec(move || {
            if !cpus.is_empty() {
                let mut set: libc::cpu_set_t = core::mem::zeroed();
                for &c in &cpus {
                    libc::CPU_SET(c, &mut set);
                }
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set);
            }
            if nice != 0 {
                libc::setpriority(libc::PRIO_PROCESS, 0, nice);
            }
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting {} ({})", r.spec.name, r.binary.display()))
}

fn write_state(path: &Path, procs: &[Running]) {
    let table: Vec<_> = procs
        .iter()
        .map(|r| {
            serde_json::json!({
                "name": r.spec.name,
                "kind": r.spec.kind,
                "pid": r.child.as_ref().map(|c| c.id()),
                "restarts": r.restarts,
                "gave_up": r.gave_up,
                "last_exit": r.last_exit,
            })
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

/// Runs the plan until SIGINT/SIGTERM (or `opts.seconds`). Returns the number of unplanned process exits.
pub fn run(plan: &Plan, opts: &UpOptions) -> Result<u32> {
    let root = plan.file.root.clone();
    let stop = kino_rt::signals::install_stop_handlers();
    let bus = Bus::with_qos(&root, "supervisor", source::SUPERVISOR, plan.qos.clone())?;
    let services = ServiceSet::create(&bus).context("pre-creating the bus services")?;
    log(
        &root,
        format!("pre-created {} services", services.names().len()),
    );
    let mut safety = bus.publisher::<SafetyOverride>()?;
    if let Some(d) = &opts.log_dir {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let mut procs: Vec<Running> = plan
        .file
        .process
        .iter()
        .zip(&plan.binaries)
        .map(|(s, b)| Running {
            spec: s.clone(),
            binary: b.clone(),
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
    loop {
        if finished {
            break;
        }
        if stop.load(Ordering::Relaxed) {
            log(&root, "stop requested");
            break;
        }
        if let Some(s) = opts.seconds {
            if t0.elapsed().as_secs_f64() >= s {
                break;
            }
        }
        let mut changed = false;
        for r in procs.iter_mut() {
            if let Some(child) = r.child.as_mut() {
                if let Ok(Some(status)) = child.try_wait() {
                    let desc = format!("{status}");
                    r.child = None;
                    r.last_exit = Some(desc.clone());
                    unplanned += 1;
                    changed = true;
                    if opts.exit_with.as_deref() == Some(r.spec.name.as_str()) {
                        log(
                            &root,
                            format!("{} finished ({desc}); ending the run", r.spec.name),
                        );
                        r.gave_up = true;
                        unplanned -= 1;
                        finished = true;
                    } else if r.spec.kind == "control" {
                        control_dead = true;
                        let mut o = SafetyOverride {
                            mode: ControlMode::Damping as u32,
                            ..Default::default()
                        };
                        o.reason = Text::new("control process died").unwrap_or_default();
                        let _ = safety.publish(&o);
                        log(
                            &root,
                            format!(
                                "CONTROL DIED ({desc}): commanded the backend to damping; control is not restarted \
                                 automatically — inspect, then restart the run"
                            ),
                        );
                        r.gave_up = true;
                    } else if r.spec.restart && r.restarts < plan.file.restart_budget {
                        let backoff = plan
                            .file
                            .restart_backoff_ms
                            .saturating_mul(1 << r.restarts.min(5))
                            .min(5000);
                        log(
                            &root,
                            format!(
                                "{} exited ({desc}); restarting in {backoff} ms",
                                r.spec.name
                            ),
                        );
                        r.next_start = Some(Instant::now() + Duration::from_millis(backoff));
                    } else {
                        log(
                            &root,
                            format!(
                                "{} exited ({desc}); restart budget used up, not restarting",
                                r.spec.name
                            ),
                        );
                        r.gave_up = true;
                    }
                }
            }
            if r.child.is_none() && !r.gave_up {
                if let Some(at) = r.next_start {
                    if Instant::now() >= at {
                        // A dead predecessor's iceoryx2 resources go first, so the new process can open its ports.
                        kino_bus::sweep_dead_nodes(&root);
                        let inherit = opts.inherit_output.contains(&r.spec.name);
                        match spawn(&root, r, opts.log_dir.as_deref(), inherit) {
                            Ok(c) => {
                                log(&root, format!("started {} (pid {})", r.spec.name, c.id()));
                                if r.last_exit.is_some() {
                                    r.restarts += 1;
                                }
                                r.child = Some(c);
                                r.next_start = None;
                            }
                            Err(e) => {
                                log(&root, format!("{e:#}"));
                                r.gave_up = true;
                            }
                        }
                        changed = true;
                    }
                }
            }
        }
        if control_dead {
            // Keep the damping override fresh for the backend.
            let mut o = SafetyOverride {
                mode: ControlMode::Damping as u32,
                ..Default::default()
            };
            o.reason = Text::new("control process died").unwrap_or_default();
            let _ = safety.publish(&o);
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
    log(&root, "all processes stopped, services released");
    Ok(unplanned)
}

fn shutdown(root: &str, procs: &mut [Running]) {
    // Stop in reverse start order so consumers go before producers and the control loop before its backend.
    for r in procs.iter_mut().rev() {
        if let Some(c) = r.child.as_mut() {
            // SAFETY: kill has no memory-safety preconditions; the pid is our own live child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    for r in procs.iter_mut().rev() {
        if let Some(mut c) = r.child.take() {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(10))
                    }
                    _ => {
                        log(
                            root,
                            format!("{} did not stop on SIGTERM; killing it", r.spec.name),
                        );
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
    }
}
