//! `executive`: runs one task on the bus. Polls robot state, control status and object state at 50 Hz, decides with
//! [`kino_executive::Executive`], publishes goals to `control` and planner records for the recorder, and writes a
//! JSON summary at the end.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use ipc_schemas::{source, ControlStatus, Goal, ObjectState, PlannerLog, RobotState};
use kino_bus::Bus;
use kino_executive::journal::{Entry, Journal};
use kino_executive::{
    BuiltinPlanner, BusRealizer, Executive, ExecutiveConfig, Inputs, Planner, Resume, Summary,
    VlmBusPlanner, WholeBodyReach,
};
use kino_keyframes::library::{Library, Task};

#[derive(Parser, Debug)]
#[command(
    name = "executive",
    about = "KINO-RT executive: the event-driven planning loop"
)]
struct Args {
    #[arg(long, default_value = "g1")]
    root: String,
    /// The operator's instruction.
    #[arg(long, default_value = "Pick up the box and place it at the target.")]
    instruction: String,
    /// Task of the built-in planner: box or bucket.
    #[arg(long, default_value = "box")]
    task: String,
    /// Planner: builtin, or vlm (ask the vlm_gateway process over the bus; falls back to builtin).
    #[arg(long, default_value = "builtin")]
    planner: String,
    /// Placement target x,y[,z[,yaw]] (m, rad, world). Without z the object is placed at the height it rests at
    /// when first seen.
    #[arg(long, value_delimiter = ',', default_values_t = [2.5, 1.0])]
    target: Vec<f64>,
    /// Keyframe library file (default: the embedded G1 library).
    #[arg(long)]
    library: Option<PathBuf>,
    /// Task timeout, s.
    #[arg(long, default_value_t = 300.0)]
    timeout_s: f64,
    /// Timeout of one VLM request over the bus, s.
    #[arg(long, default_value_t = 60.0)]
    vlm_timeout_s: f64,
    /// Write the summary JSON here.
    #[arg(long)]
    summary_json: Option<PathBuf>,
    /// The task's journal (append-only, fsync'd): every finished stage is written to it, and an executive started
    /// on an existing journal of the same task continues from where it stands (a restart after a crash or kill).
    #[arg(long)]
    journal: Option<PathBuf>,
    /// Control runs the whole-body keyframe controller (`control --wbc`): place the goals where it can realise
    /// them standing (see `WholeBodyReach`).
    #[arg(long)]
    whole_body: bool,
    /// The clock of goal times, timeouts and object speeds: wall, or robot (the robot state's tick counter at
    /// --robot-hz: the simulated time when physics runs in lockstep, faster or slower than the wall clock).
    #[arg(long, value_enum, default_value_t = Clock::Wall)]
    clock: Clock,
    /// Rate of the robot state's tick counter, Hz (MuJoCo's 2 ms step, the G1's 500 Hz lowstate).
    #[arg(long, default_value_t = 500.0)]
    robot_hz: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Clock {
    Wall,
    Robot,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let task = match args.task.as_str() {
        "box" => Task::Box,
        "bucket" => Task::Bucket,
        other => bail!("unknown task {other:?} (box, bucket)"),
    };
    if !(2..=4).contains(&args.target.len()) || args.target.iter().any(|v| !v.is_finite()) {
        bail!("--target takes x,y[,z[,yaw]] (finite numbers)");
    }
    let target = [
        args.target[0],
        args.target[1],
        *args.target.get(2).unwrap_or(&f64::NAN),
        *args.target.get(3).unwrap_or(&0.0),
    ];
    let library = match &args.library {
        Some(p) => {
            Library::load(p).with_context(|| format!("loading keyframe library {}", p.display()))?
        }
        None => Library::embedded_g1(),
    };
    let stop = kino_rt::signals::install_stop_handlers();
    let bus = Bus::new(&args.root, "executive", source::EXECUTIVE)?;
    let mut goals = bus.publisher::<Goal>()?;
    let mut log = bus.publisher::<PlannerLog>()?;
    let mut state = bus.subscriber::<RobotState>()?;
    let mut status = bus.subscriber::<ControlStatus>()?;
    let mut object = bus.subscriber::<ObjectState>()?;
    let realizer = BusRealizer::new(&bus, Duration::from_secs(10))?;
    let builtin = BuiltinPlanner::new(&library, task).context("building the built-in planner")?;
    let fallback = BuiltinPlanner::new(&library, task)?;
    let planner: Box<dyn Planner> = match args.planner.as_str() {
        "builtin" => Box::new(builtin),
        "vlm" => Box::new(VlmBusPlanner::new(
            &bus,
            Duration::from_secs_f64(args.vlm_timeout_s),
        )?),
        other => bail!("unknown planner {other:?} (builtin, vlm)"),
    };
    let cfg = ExecutiveConfig {
        task_timeout_s: args.timeout_s,
        whole_body: args.whole_body.then(WholeBodyReach::default),
        ..Default::default()
    };
    let mut ex = Executive::new(
        cfg,
        library,
        planner,
        Some(fallback),
        realizer,
        &args.instruction,
        target,
    );
    eprintln!(
        "executive[{}]: \"{}\" with the {} planner",
        args.root, args.instruction, args.planner
    );
    if !(args.robot_hz.is_finite() && args.robot_hz > 0.0) {
        bail!("--robot-hz must be positive, got {}", args.robot_hz);
    }
    let mut journal = match &args.journal {
        Some(p) => {
            let (mut j, loaded) = Journal::open(p)?;
            if loaded.torn_tail {
                eprintln!(
                    "executive[{}]: the journal's last line was cut short (killed while writing): ignored",
                    args.root
                );
            }
            match ex.resume(&loaded.entries) {
                Resume::Fresh => j.append(&ex.start_entry())?,
                Resume::Resumed { .. } => {}
                Resume::Done(summary) => {
                    // Killed after the task ended but before exiting: report the same outcome again.
                    eprintln!(
                        "executive[{}]: the journal holds a finished task",
                        args.root
                    );
                    return finish(&args, &summary);
                }
            }
            Some(j)
        }
        None => None,
    };
    let t0 = Instant::now();
    let mut tick0 = None::<u64>;
    let mut seq_log = 0u64;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && !ex.is_done() {
        state.poll();
        status.poll();
        object.poll();
        let now_s = match (args.clock, state.latest()) {
            (Clock::Wall, _) => t0.elapsed().as_secs_f64(),
            (Clock::Robot, Some(s)) => {
                let t0 = *tick0.get_or_insert(s.tick);
                s.tick.saturating_sub(t0) as f64 / args.robot_hz
            }
            (Clock::Robot, None) => 0.0,
        };
        let inp = Inputs {
            now_s,
            state: state.latest(),
            status: status.latest(),
            object: object.latest(),
        };
        let goal = ex.step(&inp);
        // The journal first: a stage's goals are on disk before control can follow them, so an executive killed in
        // between finds the stage it sent (and one killed before publishing finds a goal control never had).
        for e in ex.take_journal() {
            if let Some(j) = journal.as_mut() {
                j.append(&e)?;
            }
        }
        if let Some(g) = goal {
            goals.publish(&g)?;
        }
        // Control (re)connecting later still gets the current goal.
        goals.refresh();
        for line in ex.take_log() {
            eprintln!("executive[{}] {:7.2} s: {line}", args.root, now_s);
            seq_log += 1;
            let mut m = PlannerLog::default();
            let rec = serde_json::json!({"t_s": now_s, "seq": seq_log, "event": line});
            if m.json.set(&rec.to_string()).is_ok() {
                let _ = log.publish(&m);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let summary = ex.summary();
    if let (Some(j), true) = (journal.as_mut(), ex.is_done()) {
        j.append(&Entry::Done {
            summary: Box::new(summary.clone()),
        })?;
    }
    finish(&args, &summary)
}

/// Writes the summary file and prints the outcome.
fn finish(args: &Args, summary: &Summary) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)?;
    if let Some(p) = &args.summary_json {
        std::fs::write(p, &json).with_context(|| format!("writing {}", p.display()))?;
    }
    eprintln!(
        "executive[{}]: task_complete={} success={} object_error={}",
        args.root,
        summary.task_complete,
        summary.success,
        summary
            .object_error_m
            .map(|d| format!("{d:.3} m"))
            .unwrap_or("-".into())
    );
    Ok(())
}
