//! `kino eval`: random trials of the task (`kino_launch::eval`), or with `--map-out` the success-rate map over a
//! grid of placement targets.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use kino_launch::eval::{self, map, TrialSetup};
use kino_launch::scenario::{Backend, Object};

use crate::output::{kino_exe, print};

#[derive(clap::Args)]
pub struct Args {
    /// Number of trials.
    #[arg(long, default_value_t = 10)]
    pub trials: usize,
    /// Random seed of the trial layouts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Start at this trial of the seed's sequence (trial numbers stay the sequence's): reruns one trial of a
    /// longer evaluation alone, e.g. `--first 37 --trials 1`.
    #[arg(long, default_value_t = 0)]
    pub first: usize,
    #[arg(long, value_enum, default_value_t = Object::Box)]
    pub object: Object,
    /// The backend of every trial: the kinematic plant (fast; measures the planning stack) or MuJoCo physics
    /// (the walking policy and the whole-body controller; ~10–60 s of wall time per trial on 2 cores).
    #[arg(long, value_enum, default_value_t = Backend::Kinematic)]
    pub sim: Backend,
    /// Success-rate map: instead of the random trials (--trials, --seed are then unused), run --trials-per-cell
    /// trials at each cell of a --grid × --grid grid of placement targets covering ±2 m around the object, which
    /// starts at (1.5, 0) (cells whose centre is not 0.2–2.0 m from it are not run), and draw the map to this PNG.
    /// The JSON's rates and results are then the grid's, and it gains `map: {png, grid, cells}`.
    #[arg(long)]
    pub map_out: Option<PathBuf>,
    /// Cells per side of the map (--map-out); each trial takes ~17 s on the kinematic plant.
    #[arg(long, default_value_t = 5)]
    pub grid: usize,
    /// Keep each trial's recording (`recording.mcap`, and the summary) in its run directory,
    /// `$TMPDIR/kino-eval-PID-TRIAL`, to look into a failed trial afterwards (its path is printed).
    #[arg(long)]
    pub record: bool,
    /// MuJoCo: every trial plans with the object pose from the head camera's AprilTags (the `perception`
    /// process, physics paced to the wall clock: ~45–90 s a trial) instead of the simulator's ground truth; the
    /// success is still the physics' own final pose.
    #[arg(long)]
    pub perception: bool,
    /// Task timeout of each trial, s (default: `kino demo`'s, 900 for lockstep MuJoCo; 240 with --perception).
    #[arg(long)]
    pub timeout_s: Option<f64>,
    /// Trials per cell of the map (--map-out).
    #[arg(long, default_value_t = 1)]
    pub trials_per_cell: usize,
}

pub fn run(a: Args, json: bool) -> Result<()> {
    let kino = kino_exe()?;
    if a.perception && a.sim != Backend::Mujoco {
        bail!("--perception needs --sim mujoco (the kinematic plant renders no camera)");
    }
    if a.timeout_s.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
        bail!("--timeout-s takes a positive number of seconds");
    }
    let setup = TrialSetup {
        object: a.object,
        sim: a.sim,
        record: a.record,
        perception: a.perception,
        timeout_s: a.timeout_s,
    };
    let report = match &a.map_out {
        None => {
            let progress = |trial,
                            l: eval::Layout,
                            r: &eval::TrialResult,
                            dir: &std::path::Path| {
                if !json {
                    let ([ox, oy], [tx, ty]) = (l.object, l.target);
                    let ok = r.success;
                    eprintln!(
                        "trial {trial}: object ({ox:.2}, {oy:.2}) target ({tx:.2}, {ty:.2}) → success {ok} ({})",
                        dir.display()
                    );
                }
            };
            eval::run_random(&kino, setup, a.trials, a.seed, a.first, progress)
        }
        Some(png) => {
            if a.grid == 0 {
                bail!("--grid must be at least 1");
            }
            if a.trials_per_cell == 0 {
                bail!("--trials-per-cell must be at least 1");
            }
            if let Some(dir) = png.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            if !json {
                let o = map::MAP_OBJECT_AT;
                eprintln!(
                    "kino eval: success-rate map, {}×{} grid × {} trial(s), object at ({:.1}, {:.1})",
                    a.grid, a.grid, a.trials_per_cell, o[0], o[1]
                );
            }
            map::run_map(
                &kino,
                setup,
                a.grid,
                a.trials_per_cell,
                png,
                |trial, l, ok, dir| {
                    if !json {
                        let logs = if ok {
                            String::new()
                        } else {
                            format!(" (logs: {})", dir.display())
                        };
                        eprintln!(
                            "trial {trial}: target ({:.2}, {:.2}) → success {ok}{logs}",
                            l.target[0], l.target[1]
                        );
                    }
                },
            )?
        }
    };
    print(&report, json)
}
