//! `kino up` (the supervisor) and the core benchmarks: `kino bench loop`, `kino bench ipc`, `kino bench isolation`.
//!
//! `kino up` records by default: it adds a `recorder` process writing `<run dir>/recording.mcap` (see [`with_recorder`]).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::prelude::ZeroCopySend;
use ipc_schemas::{source, Header, Message, Topic};
use kino_bus::Bus;

use crate::supervisor::{self, bin_dir, Plan, UpOptions};

#[derive(clap::Args)]
pub struct Args {
    /// Launch file (TOML). See tools/launch/*.toml.
    pub launch: PathBuf,
    /// Stop after this many seconds.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Write the process table (pids, restarts) as JSON here whenever it changes.
    #[arg(long)]
    pub state_file: Option<PathBuf>,
    /// Write each process's output to <dir>/<name>.log.
    #[arg(long)]
    pub log_dir: Option<PathBuf>,
    /// Validate the launch file and exit.
    #[arg(long)]
    pub check: bool,
    /// Do not record the run. By default a `recorder` process writes every topic to <run-dir>/recording.mcap
    /// (unless the launch file has a recorder of its own).
    #[arg(long)]
    pub no_record: bool,
    /// Run directory of the recording (default: runs/up-<unix seconds>).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let plan = Plan::load(&a.launch)?;
    if a.check {
        println!(
            "{}: ok ({} processes, root {:?})",
            a.launch.display(),
            plan.file.process.len(),
            plan.file.root
        );
        return Ok(());
    }
    let mut plan = plan;
    let mut recording = None;
    if a.no_record {
        // Nothing to add.
    } else if let Some(p) = plan.file.process.iter().find(|p| is_recorder(p)) {
        eprintln!(
            "kino up: the launch file records the run itself (process {:?})",
            p.name
        );
    } else if !bin_dir().join("recorder").is_file() {
        eprintln!(
            "kino up: not recording: {} is missing (build it: cargo build --release -p kino_recorder)",
            bin_dir().join("recorder").display()
        );
    } else {
        let run_dir = a.run_dir.clone().unwrap_or_else(|| {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            PathBuf::from("runs").join(format!("up-{t}"))
        });
        let (file, path) = with_recorder(plan.file.clone(), &run_dir)?;
        plan = Plan::validate(file)?;
        eprintln!("kino up: run directory {}", run_dir.display());
        eprintln!("kino up: recording to {}", path.display());
        recording = Some(path);
    }
    let opts = UpOptions {
        seconds: a.seconds,
        state_file: a.state_file,
        log_dir: a.log_dir,
        ..Default::default()
    };
    let exits = supervisor::run(&plan, &opts)?;
    eprintln!("kino up: {exits} unplanned process exit(s) during the run");
    if let Some(p) = &recording {
        if finished_mcap(p) {
            eprintln!("kino up: recording {} finished cleanly", p.display());
        } else {
            eprintln!(
                "kino up: recording {} was not finished cleanly (no MCAP footer); `kino inspect --recover` \
                 rewrites it with a summary",
                p.display()
            );
        }
    }
    Ok(())
}

/// The file name of the recording `kino up` adds, inside the run directory.
pub const RECORDING_NAME: &str = "recording.mcap";

fn is_recorder(p: &supervisor::ProcessSpec) -> bool {
    p.kind == "recorder"
        || p.binary
            .as_deref()
            .and_then(Path::file_name)
            .is_some_and(|n| n == "recorder")
}

/// The CPUs the control process of a launch file is pinned to (`--cpu N` or its `cpus`).
fn control_cpus(file: &supervisor::LaunchFile) -> Vec<usize> {
    let mut out = Vec::new();
    for p in file.process.iter().filter(|p| p.kind == "control") {
        out.extend(&p.cpus);
        let mut args = p.args.iter();
        while let Some(arg) = args.next() {
            let v = match arg.strip_prefix("--cpu=") {
                Some(v) => Some(v.to_string()),
                None if arg == "--cpu" => args.next().cloned(),
                None => None,
            };
            if let Some(c) = v.and_then(|v| v.parse().ok()) {
                out.push(c);
            }
        }
    }
    out
}

/// Adds a `recorder` process writing `<run_dir>/recording.mcap` to a launch file; returns the file and the path.
/// The recorder is started first (so it sees the set from its first message) and therefore stopped last, keeps
/// off the control process's CPU, and is not restarted: a second recorder could not reuse the file name, and
/// what the first one wrote stays readable (`kino inspect --recover` completes a file cut short).
fn with_recorder(
    mut file: supervisor::LaunchFile,
    run_dir: &Path,
) -> Result<(supervisor::LaunchFile, PathBuf)> {
    std::fs::create_dir_all(run_dir)
        .with_context(|| format!("creating the run directory {}", run_dir.display()))?;
    let path = run_dir.join(RECORDING_NAME);
    if path.exists() {
        bail!(
            "{} exists already: pass another --run-dir (or --no-record)",
            path.display()
        );
    }
    let ncpu = kino_rt::num_cpus();
    let control = control_cpus(&file);
    let cpus: Vec<usize> = if control.is_empty() {
        vec![]
    } else {
        (0..ncpu).filter(|c| !control.contains(c)).collect()
    };
    let mut name = "recorder".to_string();
    while file.process.iter().any(|p| p.name == name) {
        name.push('_');
    }
    file.process.insert(
        0,
        supervisor::ProcessSpec {
            name,
            kind: "recorder".into(),
            binary: None,
            args: vec![
                "--out".into(),
                run_dir.display().to_string(),
                "--name".into(),
                RECORDING_NAME.into(),
            ],
            cpus,
            nice: 0,
            restart: false,
            pass_root: true,
        },
    );
    Ok((file, path))
}

/// Whether an MCAP file ends with the closing magic, i.e. its writer finished it (footer and summary written).
fn finished_mcap(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; 8];
    f.seek(SeekFrom::End(-8)).is_ok() && f.read_exact(&mut tail).is_ok() && &tail == MAGIC
}

pub(crate) fn unique_root(prefix: &str) -> String {
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        kino_rt::now_ns() % 1_000_000
    )
}

pub(crate) fn bin(name: &str) -> Result<PathBuf> {
    let p = bin_dir().join(name);
    if !p.is_file() {
        bail!(
            "{} not found next to kino (build the workspace: cargo build --release)",
            p.display()
        );
    }
    Ok(p)
}

pub(crate) fn spawn_quiet(cmd: &mut Command) -> Result<Child> {
    cmd.stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    cmd.spawn().context("spawning a benchmark process")
}

pub(crate) fn read_json(p: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    Ok(serde_json::from_str(&text)?)
}

/// One control + kinematic-plant run of `seconds` in real-time mode; returns (control report, sim report).
pub fn loop_run(
    root: &str,
    seconds: f64,
    during: impl FnOnce(&str) -> Result<()>,
) -> Result<(serde_json::Value, serde_json::Value)> {
    let dir = std::env::temp_dir().join(format!("kino-bench-{root}"));
    std::fs::create_dir_all(&dir)?;
    let sim_json = dir.join("sim.json");
    let ctl_json = dir.join("control.json");
    let ncpu = kino_rt::num_cpus();
    let ctl_cpu = ncpu.saturating_sub(1);
    let mut sim = spawn_quiet(
        Command::new(bin("sim")?)
            .args(["--root", root, "--report-json"])
            .arg(&sim_json),
    )?;
    std::thread::sleep(Duration::from_millis(200));
    let ctl_args = [
        "--root".to_string(),
        root.to_string(),
        "--cpu".into(),
        ctl_cpu.to_string(),
        "--seconds".into(),
        seconds.to_string(),
        "--report-json".into(),
        ctl_json.display().to_string(),
    ];
    let mut ctl = spawn_quiet(Command::new(bin("control")?).args(&ctl_args))?;
    let r = during(root);
    let status = ctl.wait()?;
    // SAFETY: kill has no memory-safety preconditions; the pid is our live child.
    unsafe { libc::kill(sim.id() as i32, libc::SIGTERM) };
    sim.wait()?;
    r?;
    if !status.success() {
        bail!("control exited with {status}");
    }
    Ok((read_json(&ctl_json)?, read_json(&sim_json)?))
}

#[derive(clap::Args)]
pub struct BenchLoopArgs {
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    #[arg(long)]
    pub json: bool,
}

pub fn bench_loop(a: BenchLoopArgs) -> Result<()> {
    let root = unique_root("bench-loop");
    let (ctl, sim) = loop_run(&root, a.seconds, |_| Ok(()))?;
    let l = &ctl["loop"];
    let out = serde_json::json!({
        "seconds": a.seconds,
        "ticks": l["ticks"],
        "overruns": l["overruns"],
        "skipped_ticks": l["skipped_ticks"],
        "wake_latency_us": l["wake_latency_us"],
        "compute_us": {"p50": l["compute_us"]["p50"], "p99": l["compute_us"]["p99"], "max": l["compute_us"]["max"]},
        "allocations_in_loop": l["allocations_in_loop"],
        "voluntary_switches_per_tick": l["voluntary_switches_per_tick"],
        "involuntary_switches": l["involuntary_switches"],
        "rt": ctl["rt"],
        "backend": sim,
    });
    print_out(&out, a.json);
    Ok(())
}

/// One JSON object on a line with `--json`, pretty-printed otherwise.
pub(crate) fn print_out(v: &serde_json::Value, json: bool) {
    if json {
        println!("{v}");
    } else {
        println!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
    }
}

// ---------------------------------------------------------------- ipc benchmark

/// 1 KiB message for the IPC benchmark.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("kino::bench::Blob1k")]
#[repr(C)]
pub struct Blob {
    header: Header,
    data: [u8; 1000],
}

impl Default for Blob {
    fn default() -> Self {
        Self {
            header: Header::default(),
            data: [0; 1000],
        }
    }
}

/// Ping and pong ride on two latest-value topics of a private root (the bench's own types, not the robot's).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("kino::bench::Ping")]
#[repr(C)]
pub struct Ping(Blob);
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("kino::bench::Pong")]
#[repr(C)]
pub struct Pong(Blob);

impl Message for Ping {
    const TOPIC: Topic = Topic::Goal;
    fn header(&self) -> &Header {
        &self.0.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.0.header
    }
}
impl Message for Pong {
    const TOPIC: Topic = Topic::ControlStatus;
    fn header(&self) -> &Header {
        &self.0.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.0.header
    }
}

#[derive(clap::Args)]
pub struct BenchIpcArgs {
    #[arg(long, default_value_t = 20000)]
    pub round_trips: usize,
    #[arg(long)]
    pub json: bool,
}

fn stats_us(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let p = |q: f64| v[((v.len() as f64 - 1.0) * q).round() as usize];
    serde_json::json!({"p50": p(0.5), "p99": p(0.99), "max": v[v.len() - 1]})
}

fn pin(cpu: usize) {
    let _ = kino_rt::set_affinity(cpu.min(kino_rt::num_cpus() - 1));
}

fn bench_typed(n: usize) -> Result<Vec<f64>> {
    let root = unique_root("bench-ipc-typed");
    let r2 = root.clone();
    let echo = std::thread::spawn(move || -> Result<()> {
        pin(1);
        let bus = Bus::new(&r2, "echo", source::TEST)?;
        let mut sub = bus.subscriber::<Ping>()?;
        let mut publ = bus.publisher::<Pong>()?;
        let mut done = 0;
        let t0 = Instant::now();
        while done < n && t0.elapsed() < Duration::from_secs(60) {
            if let Some(p) = sub.next()? {
                publ.publish(&Pong(p.0))?;
                done += 1;
            }
        }
        Ok(())
    });
    pin(0);
    let bus = Bus::new(&root, "ping", source::TEST)?;
    let mut publ = bus.publisher::<Ping>()?;
    let mut sub = bus.subscriber::<Pong>()?;
    std::thread::sleep(Duration::from_millis(100));
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = kino_rt::now_ns();
        publ.publish(&Ping::default())?;
        let seq = publ.last_seq();
        loop {
            if let Some(p) = sub.next()? {
                if p.0.header.seq > 0 && p.0.header.stamp_ns >= t {
                    let _ = seq;
                    break;
                }
            }
            if kino_rt::now_ns() - t > 1_000_000_000 {
                bail!("typed bus echo timed out");
            }
        }
        out.push((kino_rt::now_ns() - t) as f64 / 1000.0);
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    Ok(out)
}

fn bench_raw(n: usize) -> Result<Vec<f64>> {
    use iceoryx2::prelude::*;
    let root = unique_root("bench-ipc-raw");
    let mk = |name: &str| -> Result<ServiceName> {
        ServiceName::new(&format!("kino/{root}/raw/{name}")).map_err(|e| anyhow::anyhow!("{e:?}"))
    };
    let (ping_name, pong_name) = (mk("ping")?, mk("pong")?);
    let (p2, q2) = (ping_name, pong_name);
    let echo = std::thread::spawn(move || -> Result<()> {
        pin(1);
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let ping = node
            .service_builder(&p2)
            .publish_subscribe::<Blob>()
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let pong = node
            .service_builder(&q2)
            .publish_subscribe::<Blob>()
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let sub = ping
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let publ = pong
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let mut done = 0;
        let t0 = Instant::now();
        while done < n && t0.elapsed() < Duration::from_secs(60) {
            if let Ok(Some(s)) = sub.receive() {
                let _ = publ.send_copy(*s.payload());
                done += 1;
            }
        }
        Ok(())
    });
    pin(0);
    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let ping = node
        .service_builder(&ping_name)
        .publish_subscribe::<Blob>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let pong = node
        .service_builder(&pong_name)
        .publish_subscribe::<Blob>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let publ = ping
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let sub = pong
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    std::thread::sleep(Duration::from_millis(100));
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = kino_rt::now_ns();
        publ.send_copy(Blob::default())
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        loop {
            if let Ok(Some(_)) = sub.receive() {
                break;
            }
            if kino_rt::now_ns() - t > 1_000_000_000 {
                bail!("raw iceoryx2 echo timed out");
            }
        }
        out.push((kino_rt::now_ns() - t) as f64 / 1000.0);
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    Ok(out)
}

fn bench_uds(n: usize) -> Result<Vec<f64>> {
    use std::io::{Read, Write};
    let (mut a, mut b) = std::os::unix::net::UnixStream::pair()?;
    let echo = std::thread::spawn(move || -> std::io::Result<()> {
        pin(1);
        let mut buf = [0u8; 1024];
        for _ in 0..n {
            b.read_exact(&mut buf)?;
            b.write_all(&buf)?;
        }
        Ok(())
    });
    pin(0);
    let mut buf = [0u8; 1024];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let t = kino_rt::now_ns();
        a.write_all(&buf)?;
        a.read_exact(&mut buf)?;
        out.push((kino_rt::now_ns() - t) as f64 / 1000.0);
    }
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    Ok(out)
}

pub fn bench_ipc(a: BenchIpcArgs) -> Result<()> {
    let n = a.round_trips.max(100);
    let typed = bench_typed(n)?;
    let raw = bench_raw(n)?;
    let uds = bench_uds(n)?;
    let (t, r, u) = (stats_us(typed), stats_us(raw), stats_us(uds));
    let ratio = |k: &str| t[k].as_f64().unwrap_or(0.0) / r[k].as_f64().unwrap_or(1.0).max(1e-9);
    let out = serde_json::json!({
        "message_bytes": std::mem::size_of::<Blob>(),
        "round_trips": n,
        "typed_bus_us": t,
        "raw_iceoryx2_us": r,
        "unix_socket_us": u,
        "ratio_bus_over_raw": {"p50": ratio("p50"), "p99": ratio("p99")},
        "note": "typed bus = the latest-value blackboard path the control loop uses; raw = iceoryx2 publish-subscribe send_copy/receive; both busy-poll, threads pinned to CPU 0 and 1",
    });
    print_out(&out, a.json);
    Ok(())
}

// ---------------------------------------------------------------- isolation benchmark

#[derive(clap::Args)]
pub struct BenchIsolationArgs {
    /// Length of each phase, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    #[arg(long)]
    pub json: bool,
}

/// Fault helpers run as `kino fault-helper <mode>` processes.
#[derive(clap::Args)]
pub struct FaultHelperArgs {
    #[arg(long)]
    pub root: String,
    /// churn: open readers of the loop's services and a planner-record publisher; flood: publish planner records
    /// as fast as possible; hog: burn a CPU.
    pub mode: String,
    #[arg(long)]
    pub cpu: Option<usize>,
}

pub fn fault_helper(a: FaultHelperArgs) -> Result<()> {
    if let Some(c) = a.cpu {
        let _ = kino_rt::set_affinity(c);
    }
    let stop = kino_rt::signals::install_stop_handlers();
    match a.mode.as_str() {
        "churn" => {
            let bus = Bus::new(&a.root, "fault-churn", source::TEST)?;
            let mut s1 = bus.subscriber::<ipc_schemas::RobotState>()?;
            let mut s2 = bus.subscriber::<ipc_schemas::JointCommand>()?;
            let mut s3 = bus.subscriber::<ipc_schemas::ControlStatus>()?;
            let mut s4 = bus.subscriber::<ipc_schemas::Goal>()?;
            // A latest-value topic has exactly one writer (the backend owns the object state): the churn publishes
            // on an event stream, whose connections come and go with it.
            let mut publ = bus.publisher::<ipc_schemas::PlannerLog>()?;
            let mut m = ipc_schemas::PlannerLog::default();
            m.json.set("{\"churn\":true}").ok();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                s1.poll();
                s2.poll();
                s3.poll();
                s4.poll();
                let _ = publ.publish(&m);
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        "flood" => {
            let bus = Bus::new(&a.root, "fault-flood", source::TEST)?;
            let mut publ = bus.publisher::<ipc_schemas::PlannerLog>()?;
            let mut m = ipc_schemas::PlannerLog::default();
            m.json.set("{\"flood\":true}").ok();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = publ.publish(&m);
            }
        }
        "hog" => {
            let mut x = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                std::hint::black_box(x);
            }
        }
        other => bail!("unknown fault-helper mode {other:?} (churn, flood, hog)"),
    }
    Ok(())
}

/// The core issue's misbehaving neighbours on CPU 0 (the control loop is pinned to the last CPU) for `seconds`: a
/// planner-record flood, a CPU hog, and a bus client that is killed with SIGKILL and restarted every 200 ms.
/// Returns the number of kills.
pub(crate) fn run_fault_helpers(kino: &Path, root: &str, seconds: f64) -> Result<u64> {
    let other = 0usize;
    let helper = |mode: &str| -> Result<Child> {
        spawn_quiet(Command::new(kino).args([
            "fault-helper",
            "--root",
            root,
            "--cpu",
            &other.to_string(),
            mode,
        ]))
    };
    let mut kills = 0;
    let mut flood = helper("flood")?;
    let mut hog = helper("hog")?;
    let t0 = Instant::now();
    let mut churn = helper("churn")?;
    while t0.elapsed().as_secs_f64() < seconds - 0.2 {
        std::thread::sleep(Duration::from_millis(200));
        let _ = churn.kill(); // SIGKILL
        let _ = churn.wait();
        kills += 1;
        churn = helper("churn")?;
    }
    let _ = churn.kill();
    let _ = churn.wait();
    for c in [&mut flood, &mut hog] {
        // SAFETY: kill has no memory-safety preconditions; the pid is our live child.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let _ = c.wait();
    }
    Ok(kills)
}

pub fn bench_isolation(a: BenchIsolationArgs) -> Result<()> {
    let kino = std::env::current_exe()?;
    let base_root = unique_root("bench-iso-base");
    let (base_ctl, base_sim) = loop_run(&base_root, a.seconds, |_| Ok(()))?;
    let fault_root = unique_root("bench-iso-fault");
    let seconds = a.seconds;
    let mut kills = 0u64;
    let (fault_ctl, fault_sim) = loop_run(&fault_root, a.seconds, |root| {
        kills = run_fault_helpers(&kino, root, seconds)?;
        Ok(())
    })?;
    let g = |v: &serde_json::Value, k: &str, p: &str| v["loop"][k][p].as_f64().unwrap_or(0.0);
    let p99_ratio =
        g(&fault_ctl, "wake_latency_us", "p99") / g(&base_ctl, "wake_latency_us", "p99").max(1.0);
    let invalid = base_sim["invalid_commands"].as_u64().unwrap_or(0)
        + fault_sim["invalid_commands"].as_u64().unwrap_or(0);
    let out = serde_json::json!({
        "seconds_per_phase": a.seconds,
        "baseline": base_ctl["loop"],
        "fault": fault_ctl["loop"],
        "fault_helper_kills": kills,
        "p99_ratio": p99_ratio,
        "p50_ratio": g(&fault_ctl, "wake_latency_us", "p50") / g(&base_ctl, "wake_latency_us", "p50").max(1.0),
        "overruns_baseline": base_ctl["loop"]["overruns"],
        "overruns_fault": fault_ctl["loop"]["overruns"],
        "invalid_commands": invalid,
        "backend_damping_steps_baseline": base_sim["backend_damping_steps"],
        "backend_damping_steps_fault": fault_sim["backend_damping_steps"],
    });
    print_out(&out, a.json);
    Ok(())
}
