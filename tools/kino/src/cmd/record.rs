//! `kino inspect`, `kino replay`, `kino plot`, `kino bench recorder`: thin fronts of `kino_recorder`.
//! `kino bench recorder` also runs the control loop without and with the `recorder` process (see [`bench`]).
use anyhow::Context;
use kino_recorder::{bench, plot, read, replay};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(clap::Args)]
pub struct InspectArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Print {topics: [{topic, schema, encoding, count, rate_hz, …}], start_s, end_s, …} as JSON.
    #[arg(long)]
    pub json: bool,
    /// Rewrite a damaged file (e.g. a recorder killed with -9) into a valid one with a summary.
    #[arg(long)]
    pub recover: bool,
    /// Where --recover writes (default: FILE with `.recovered.mcap`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Bus root to publish on.
    #[arg(long, default_value = "default")]
    pub root: String,
    /// Playback speed relative to the recording.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Publish as fast as possible (latest-value subscribers may then see only some samples).
    #[arg(long)]
    pub fast: bool,
    /// Only these topics (comma-separated bus names, e.g. robot_state,object_state).
    #[arg(long, value_delimiter = ',')]
    pub topics: Option<Vec<String>>,
    /// Header stamps: shifted to now (default) or as recorded.
    #[arg(long, value_enum, default_value_t = replay::StampMode::Shifted)]
    pub stamps: replay::StampMode,
    /// Wait up to this many seconds for a subscriber on every replayed topic.
    #[arg(long, default_value_t = 0.0)]
    pub wait_s: f64,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct PlotArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Topic (JSON channel), e.g. robot_state or /control_status.
    #[arg(long)]
    pub topic: String,
    /// Field path, e.g. q[3], header.seq, wake_p99_us.
    #[arg(long)]
    pub field: String,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1000)]
    pub width: u32,
    #[arg(long, default_value_t = 500)]
    pub height: u32,
}

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Topic rates as a multiple of the real ones (500 Hz state and command, …).
    #[arg(long, default_value_t = 10.0)]
    pub multiplier: f64,
    /// Length of the throughput measurement at the multiplier, s.
    #[arg(long, default_value_t = 5.0)]
    pub duration_s: f64,
    /// Length of each control-loop phase (without, then with the recorder), s; 0 skips them.
    #[arg(long, default_value_t = 5.0)]
    pub loop_seconds: f64,
    /// Rounds of the two loop phases, interleaved (without, with, without, with, …): the ratios are the medians
    /// over the rounds, so that one host stall landing in one phase does not decide them.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Keep the recording and print its path.
    #[arg(long)]
    pub keep: bool,
    #[arg(long)]
    pub json: bool,
}

pub fn inspect(a: InspectArgs) -> anyhow::Result<()> {
    if a.recover {
        let out = a
            .out
            .clone()
            .unwrap_or_else(|| a.file.with_extension("recovered.mcap"));
        let r = read::recover(&a.file, &out)?;
        if a.json {
            println!("{}", serde_json::to_string(&r)?);
        } else {
            println!(
                "recovered {} messages on {} channels into {}{}",
                r.messages,
                r.channels,
                out.display(),
                r.input_error
                    .map(|e| format!(" (input was cut off: {e})"))
                    .unwrap_or_default()
            );
        }
        return Ok(());
    }
    let r = read::inspect(&a.file)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!("{}", r.path.display());
    println!(
        "  {} messages, {:.3} s .. {:.3} s ({:.2} s), summary: {}",
        r.messages,
        r.start_s,
        r.end_s,
        r.end_s - r.start_s,
        if r.has_summary {
            "yes"
        } else {
            "no (not finished cleanly: try --recover)"
        }
    );
    if let Some(e) = &r.error {
        println!("  reading stopped early: {e}");
    }
    println!(
        "  {:<24} {:<26} {:<9} {:>8} {:>9} {:>6} {:>9} {:>8}",
        "topic", "schema", "encoding", "count", "rate Hz", "gaps", "max gap s", "missing"
    );
    for t in &r.topics {
        println!(
            "  {:<24} {:<26} {:<9} {:>8} {:>9.2} {:>6} {:>9.3} {:>8}",
            t.topic,
            t.schema,
            t.encoding,
            t.count,
            t.rate_hz,
            t.gaps,
            t.max_interval_s,
            t.seq_missing
        );
    }
    Ok(())
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

pub fn replay(a: ReplayArgs) -> anyhow::Result<()> {
    // SAFETY: the handler only stores into an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let mut cfg = replay::ReplayConfig::new(&a.root);
    cfg.speed = if a.fast { None } else { Some(a.speed) };
    cfg.stamps = a.stamps;
    cfg.wait_for_subscribers = Duration::from_secs_f64(a.wait_s.max(0.0));
    if let Some(ts) = &a.topics {
        let topics = ts
            .iter()
            .map(|n| {
                ipc_schemas::Topic::from_name(n).with_context(|| format!("unknown topic {n:?}"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        cfg.topics = Some(topics);
    }
    let r = replay::replay(&a.file, &cfg, &STOP)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "replayed {:.2} s of recording in {:.2} s on root {}:",
            r.recorded_s, r.duration_s, a.root
        );
        for (t, n) in &r.published {
            println!("  {t:<20} {n}");
        }
    }
    Ok(())
}

pub fn plot(a: PlotArgs) -> anyhow::Result<()> {
    let s = read::series(&a.file, &a.topic, &a.field)?;
    let labelled = plot::plot_series(&s, &a.out, a.width, a.height)?;
    println!(
        "{} points of {} {} → {}{}",
        s.points.len(),
        s.topic,
        s.field,
        a.out.display(),
        if labelled {
            ""
        } else {
            " (no font found: drawn without labels; set KINO_FONT)"
        }
    );
    Ok(())
}

/// The goals: the loop's wake-latency p99 with the recorder at most 5 % above the one without it, and the
/// recorder keeping up with 10× the real rates (no queue drops, at most 0.1 % of the samples lost).
pub const GOAL_P99_RATIO: f64 = 1.05;
pub const GOAL_MULTIPLIER: f64 = 10.0;
pub const GOAL_MAX_LOSS_FRACTION: f64 = 0.001;

/// The control loop's figures of one phase, from control's --report-json.
fn loop_figures(ctl: &serde_json::Value) -> serde_json::Value {
    let l = &ctl["loop"];
    serde_json::json!({
        "ticks": l["ticks"],
        "p50_us": l["wake_latency_us"]["p50"],
        "p99_us": l["wake_latency_us"]["p99"],
        "p999_us": l["wake_latency_us"]["p999"],
        "max_us": l["wake_latency_us"]["max"],
        "compute_us": {"p50": l["compute_us"]["p50"], "p99": l["compute_us"]["p99"], "max": l["compute_us"]["max"]},
        "overruns": l["overruns"],
        "skipped_ticks": l["skipped_ticks"],
        "allocations": l["allocations_in_loop"],
        "voluntary_switches_per_tick": l["voluntary_switches_per_tick"],
        "involuntary_switches": l["involuntary_switches"],
        "rt": ctl["rt"],
    })
}

fn bench_root(tag: &str) -> String {
    format!(
        "bench-rec-{tag}-{}-{}",
        std::process::id(),
        kino_rt::now_ns() % 1_000_000
    )
}

/// The `recorder` process on `root`, off the control loop's CPU; returns once it records (it printed its path).
fn start_recorder(
    root: &str,
    out_dir: &std::path::Path,
) -> anyhow::Result<(std::process::Child, PathBuf)> {
    use std::io::BufRead;
    let bin = crate::supervisor::bin_dir().join("recorder");
    anyhow::ensure!(
        bin.is_file(),
        "{} not found next to kino (build it: cargo build --release -p kino_recorder)",
        bin.display()
    );
    let ncpu = kino_rt::num_cpus();
    // loop_run pins control to the last CPU; the recorder gets the others.
    let cpus: Vec<String> = (0..ncpu.saturating_sub(1)).map(|c| c.to_string()).collect();
    let mut cmd = std::process::Command::new(&bin);
    cmd.args(["--root", root, "--name", "loop.mcap", "--json", "--out"])
        .arg(out_dir)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null());
    if !cpus.is_empty() {
        cmd.arg("--cpus").arg(cpus.join(","));
    }
    let mut child = cmd.spawn().context("starting the recorder")?;
    let mut first = String::new();
    let stdout = child.stdout.as_mut().context("recorder stdout")?;
    std::io::BufReader::new(stdout).read_line(&mut first)?;
    match first.trim().strip_prefix("recording ") {
        Some(p) => Ok((child, PathBuf::from(p))),
        None => {
            let status = child.wait()?;
            anyhow::bail!("the recorder did not start ({status}): {first:?}")
        }
    }
}

/// Stops the recorder with SIGTERM and returns its final statistics (its --json line).
fn stop_recorder(mut child: std::process::Child) -> anyhow::Result<serde_json::Value> {
    use std::io::Read;
    // SAFETY: kill has no memory-safety preconditions; the pid is our live child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let mut rest = String::new();
    if let Some(out) = child.stdout.as_mut() {
        out.read_to_string(&mut rest)?;
    }
    let status = child.wait()?;
    anyhow::ensure!(status.success(), "the recorder exited with {status}");
    let line = rest
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("");
    Ok(serde_json::from_str(line).unwrap_or(serde_json::Value::Null))
}

/// Phase A: control + kinematic plant for `seconds` alone; phase B: the same with the `recorder` process
/// recording every topic of that root at the real rates. Returns (A, B) figures and the recorder's own figures.
fn loop_phases(
    seconds: f64,
    out_dir: &std::path::Path,
    keep: bool,
) -> anyhow::Result<(serde_json::Value, serde_json::Value, serde_json::Value)> {
    let (without, _) = super::up::loop_run(&bench_root("a"), seconds, |_| Ok(()))?;
    let root_b = bench_root("b");
    let (rec, path) = start_recorder(&root_b, out_dir)?;
    let run = super::up::loop_run(&root_b, seconds, |_| Ok(()));
    let stats = stop_recorder(rec);
    let (with, _) = run?;
    let stats = stats?;
    let topics = &stats["stats"]["topics"];
    let count = |k: &str| -> u64 {
        topics
            .as_object()
            .map(|m| m.values().map(|t| t[k].as_u64().unwrap_or(0)).sum())
            .unwrap_or(0)
    };
    let file_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(0.0);
    let recorder = serde_json::json!({
        "received": count("received"),
        "missed": count("missed"),
        "queue_drops": count("queue_drops"),
        "robot_state_received": topics["robot_state"]["received"],
        "robot_state_missed": topics["robot_state"]["missed"],
        "mcap_messages": stats["stats"]["messages"],
        "cpu_share": (f(&stats["stats"], "poller_cpu_ns") + f(&stats["stats"], "writer_cpu_ns"))
            / 1e9
            / f(&stats, "duration_s").max(1e-3),
        "file_bytes": file_bytes,
        "path": keep.then(|| path.display().to_string()),
    });
    if !keep {
        let _ = std::fs::remove_file(&path);
    }
    Ok((loop_figures(&without), loop_figures(&with), recorder))
}

/// `kino bench recorder`: phase A runs control + the kinematic plant alone for `--loop-seconds`, phase B the same
/// with the `recorder` process recording every topic of that root at the real rates (both on private roots, in
/// this one run), then the throughput measurement at `--multiplier`; the p99 wake-latency ratio B/A is compared
/// with [`GOAL_P99_RATIO`]. On a noisy host the ratio mostly measures the host: compare repeated runs.
pub fn bench(a: BenchArgs) -> anyhow::Result<()> {
    let mut cfg = bench::BenchConfig::new(a.multiplier, Duration::from_secs_f64(a.duration_s));
    cfg.keep = a.keep;
    let mut rounds = Vec::new();
    if a.loop_seconds > 0.0 {
        for _ in 0..a.rounds.max(1) {
            rounds.push(loop_phases(a.loop_seconds, &cfg.out_dir, a.keep)?);
        }
    }
    let median = |mut v: Vec<f64>| -> f64 {
        v.sort_by(|x, y| x.total_cmp(y));
        v[v.len() / 2]
    };
    let g = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(0.0);
    let ratio_of = |k: &str, r: &(serde_json::Value, serde_json::Value, serde_json::Value)| {
        g(&r.1, k) / g(&r.0, k).max(1.0)
    };
    // The round whose p99 ratio is the median is the one reported in full.
    let phases = (!rounds.is_empty()).then(|| {
        let mut idx: Vec<usize> = (0..rounds.len()).collect();
        idx.sort_by(|&i, &j| {
            ratio_of("p99_us", &rounds[i]).total_cmp(&ratio_of("p99_us", &rounds[j]))
        });
        rounds[idx[idx.len() / 2]].clone()
    });
    let r = bench::run(&cfg)?;
    let throughput_met = r.multiplier >= GOAL_MULTIPLIER
        && r.queue_drops == 0
        && r.loss_fraction <= GOAL_MAX_LOSS_FRACTION;
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(0.0);
    let mut out = serde_json::json!({
        "throughput": r,
        "goal_multiplier": GOAL_MULTIPLIER,
        "goal_max_loss_fraction": GOAL_MAX_LOSS_FRACTION,
        "goal_p99_ratio": GOAL_P99_RATIO,
    });
    let mut goal_met = serde_json::json!({ "throughput_10x": throughput_met });
    if let Some((without, with, recorder)) = &phases {
        let p99_ratio = median(rounds.iter().map(|r| ratio_of("p99_us", r)).collect());
        let p50_ratio = median(rounds.iter().map(|r| ratio_of("p50_us", r)).collect());
        out["loop_seconds"] = a.loop_seconds.into();
        out["rounds"] = rounds
            .iter()
            .map(|r| {
                serde_json::json!({
                    "p50_us": [g(&r.0, "p50_us"), g(&r.1, "p50_us")],
                    "p99_us": [g(&r.0, "p99_us"), g(&r.1, "p99_us")],
                    "overruns": [g(&r.0, "overruns"), g(&r.1, "overruns")],
                    "p99_ratio": ratio_of("p99_us", r),
                    "p50_ratio": ratio_of("p50_us", r),
                })
            })
            .collect::<Vec<_>>()
            .into();
        goal_met["no_loop_allocations"] = rounds
            .iter()
            .all(|r| r.0["allocations"] == 0 && r.1["allocations"] == 0)
            .into();
        out["loop_without_recorder"] = without.clone();
        out["loop_with_recorder"] = with.clone();
        out["loop_recorder"] = recorder.clone();
        out["p99_ratio"] = p99_ratio.into();
        out["p50_ratio"] = p50_ratio.into();
        goal_met["p99_ratio"] = (p99_ratio <= GOAL_P99_RATIO).into();
    }
    out["goal_met"] = goal_met;
    if a.json {
        println!("{out}");
        return Ok(());
    }
    let r = &out["throughput"];
    println!(
        "recorder at {}x real rates for {:.1} s: {:.0} bus samples/s, {:.0} MCAP messages/s, {:.2} MB/s in, \
         {:.2} MB/s to disk, CPU {:.1} % of one core, loss {:.4} % (goal at 10x: no queue drops, loss ≤ {} %: {})",
        r["multiplier"],
        f(r, "duration_s"),
        f(r, "messages_per_s"),
        f(r, "mcap_messages_per_s"),
        f(r, "payload_mb_per_s"),
        f(r, "file_mb_per_s"),
        f(r, "cpu_share") * 100.0,
        f(r, "loss_fraction") * 100.0,
        GOAL_MAX_LOSS_FRACTION * 100.0,
        if throughput_met { "met" } else { "NOT met" }
    );
    if let Some((without, with, recorder)) = &phases {
        for (name, l) in [("without recorder", without), ("with recorder", with)] {
            println!(
                "control loop {name} ({:.1} s): {} ticks, wake p50/p99/max {}/{}/{} µs, {} overruns, {} allocations",
                a.loop_seconds, l["ticks"], l["p50_us"], l["p99_us"], l["max_us"], l["overruns"], l["allocations"]
            );
        }
        println!(
            "recorder during the loop: {} samples received, {} missed, {} queue drops",
            recorder["received"], recorder["missed"], recorder["queue_drops"]
        );
        println!(
            "p99 ratio with/without the recorder, median of {} rounds: {:.3} (goal ≤ {GOAL_P99_RATIO}: {})",
            rounds.len(),
            f(&out, "p99_ratio"),
            if out["goal_met"]["p99_ratio"] == true {
                "met"
            } else {
                "NOT met"
            }
        );
    }
    Ok(())
}
