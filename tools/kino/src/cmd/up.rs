//! `kino up`: the supervisor with a launch file (`kino_launch::supervise`). Records by default: a `recorder`
//! process writing `<run dir>/recording.mcap` is added unless the launch file has one or `--no-record` is given;
//! `--foxglove` adds the live view.

use std::path::PathBuf;

use anyhow::Result;
use kino_launch::foxglove::with_foxglove;
use kino_launch::recording::{default_run_dir, finished_mcap, with_recorder};
use kino_launch::{bin_dir, supervise, Plan, UpOptions};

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
    /// Serve the live Foxglove view (WebSocket) on ADDR:PORT, default 127.0.0.1:8765 (another address exposes the
    /// robot's data to that network): adds a `foxglove_bridge` process unless the launch file has one.
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = kino_launch::foxglove::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
}

pub fn run(a: Args) -> Result<()> {
    let mut plan = Plan::load(&a.launch)?;
    if a.check {
        println!(
            "{}: ok ({} processes, root {:?})",
            a.launch.display(),
            plan.file.process.len(),
            plan.file.root
        );
        return Ok(());
    }
    let recorder_bin = bin_dir().join("recorder");
    let mut recording = None;
    if a.no_record {
        // Nothing to add.
    } else if let Some(p) = plan.file.process.iter().find(|p| p.is_recorder()) {
        eprintln!(
            "kino up: the launch file records the run itself (process {:?})",
            p.name
        );
    } else if !recorder_bin.is_file() {
        eprintln!(
            "kino up: not recording: {} is missing (build it: cargo build --release -p kino_recorder)",
            recorder_bin.display()
        );
    } else {
        let run_dir = a.run_dir.clone().unwrap_or_else(|| default_run_dir("up"));
        let (file, path) = with_recorder(plan.file.clone(), &run_dir, kino_rt::num_cpus())?;
        plan = Plan::validate(file)?;
        eprintln!("kino up: run directory {}", run_dir.display());
        eprintln!("kino up: recording to {}", path.display());
        recording = Some(path);
    }
    if let Some(addr) = &a.foxglove {
        plan = Plan::validate(with_foxglove(plan.file.clone(), addr, kino_rt::num_cpus()))?;
        eprintln!("kino up: Foxglove live view on ws://{addr} (layout: services/foxglove_bridge/layout/kino.json)");
    }
    let opts = UpOptions {
        seconds: a.seconds,
        state_file: a.state_file,
        log_dir: a.log_dir,
        ..Default::default()
    };
    let exits = supervise::run(&plan, &opts)?;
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
