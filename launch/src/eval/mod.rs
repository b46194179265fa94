//! `kino eval`: trial layouts (the paper's ranges, one seeded PCG generator), the trial runner (the demo as a
//! subprocess), the success tallies, and the success-rate map over a grid of placement targets ([`grid`], [`map`]).
//!
//! On the kinematic plant this measures the planning stack (planner, retargeting, path planning, executive),
//! not a policy.

pub mod grid;
pub mod map;

use std::path::Path;

use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::demo::{demo_subprocess, SUCCESS_RADIUS_M};
use crate::report::DemoReport;
use crate::scenario::{Backend, Object};

/// The note an eval summary carries, by backend.
pub fn note(sim: Backend) -> &'static str {
    match sim {
        Backend::Kinematic => "on the kinematic plant this measures the planning stack, not a policy",
        Backend::Mujoco => {
            "in MuJoCo physics: the walking policy and the whole-body controller; the place and the object error \
             are judged from the physics' own object pose"
        }
    }
}

/// A perception trial's task timeout, s (`kino demo`'s own for lockstep MuJoCo is 900): the perception runs that
/// completed took 39–90 s, look-arounds included, and a trial whose box is lost for good otherwise waits 15 minutes
/// for its verdict.
pub const PERCEPTION_TIMEOUT_S: f64 = 240.0;

/// What every trial runs: the object and the backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialSetup {
    pub object: Object,
    pub sim: Backend,
    /// Keep each trial's MCAP recording in its run directory (to look into a failed trial afterwards); off, the
    /// trials run without the recorder.
    pub record: bool,
    /// MuJoCo: the runtime plans with the object pose the head camera's tags give (`kino demo --perception`); the
    /// trial is still judged by the physics' own pose.
    pub perception: bool,
    /// The task timeout of each trial, s (`kino demo --timeout-s`); `None`: the demo's own, or
    /// [`PERCEPTION_TIMEOUT_S`] with perception.
    pub timeout_s: Option<f64>,
}

/// The stages of the paper's Table II (mean goal-reaching errors), by the keyframe-name tag that marks them.
pub const TABLE_II_STAGES: [&str; 5] = ["approach", "pick", "lift", "carry", "place"];

/// One stage's goal-reaching errors in a trial (root m, joint RMSE rad, object m), from the stage's last
/// successful keyframe.
pub type StageErrors = [Option<f64>; 3];

/// Object start and placement target of one trial (world x, y; m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Layout {
    pub object: [f64; 2],
    pub target: [f64; 2],
}

impl Layout {
    /// The object starts within the success radius of the target: the task is done before it begins (the
    /// paper's ranges put the target 0.2–2.0 m from the object, and success is within 0.3 m).
    pub fn done_at_start(&self) -> bool {
        (self.object[0] - self.target[0]).hypot(self.object[1] - self.target[1]) <= SUCCESS_RADIUS_M
    }
}

/// Random layouts in the paper's ablation ranges: the object 0.5–2.3 m from the robot within ±0.6 rad of its
/// heading, the target 0.2–2.0 m from the object in any direction. The same seed gives the same layouts.
pub struct Layouts(rand_pcg::Pcg64);

impl Layouts {
    pub fn new(seed: u64) -> Self {
        Self(rand_pcg::Pcg64::seed_from_u64(seed))
    }
}

impl Iterator for Layouts {
    type Item = Layout;
    fn next(&mut self) -> Option<Layout> {
        let r = &mut self.0;
        let d = r.random_range(0.5..2.3);
        let dir: f64 = r.random_range(-0.6..0.6);
        let object = [d * dir.cos(), d * dir.sin()];
        let td = r.random_range(0.2..2.0);
        let tdir: f64 = r.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        Some(Layout {
            object,
            target: [object[0] + td * tdir.cos(), object[1] + td * tdir.sin()],
        })
    }
}

/// The outcome of one trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialResult {
    pub approach: bool,
    pub pick: bool,
    pub place: bool,
    pub success: bool,
    /// The object's final distance from the target, m: in physics the backend's own (its object pose), on the
    /// kinematic plant the runtime's.
    pub object_error_m: Option<f64>,
    /// The object's final tilt from upright, degrees (the backend's own pose; absent on the kinematic plant).
    pub object_tilt_deg: Option<f64>,
    /// Table II: per [`TABLE_II_STAGES`] entry, the errors of its last successful keyframe (absent: none).
    pub stage_errors: [Option<StageErrors>; 5],
    /// Wall time of the trial, s.
    pub wall_s: Option<f64>,
}

impl TrialResult {
    /// A success that left the object upright by the backend's pose.
    pub fn success_upright(&self) -> bool {
        self.success && self.object_tilt_deg.is_some_and(|t| t < UPRIGHT_DEG)
    }

    fn failed() -> Self {
        Self {
            approach: false,
            pick: false,
            place: false,
            success: false,
            object_error_m: None,
            object_tilt_deg: None,
            stage_errors: [None; 5],
            wall_s: None,
        }
    }

    fn of(v: &DemoReport) -> Self {
        let object_error_m = v.backend_object_error_m.or(v.object_error_m);
        let stage_errors = TABLE_II_STAGES.map(|tag| {
            v.keyframes
                .iter()
                .rev()
                .find(|k| k.name.contains(tag) && k.succeeded == Some(true))
                .map(|k| [k.root_err_m, k.joint_rmse_rad, k.object_err_m])
        });
        let place = object_error_m.is_some_and(|e| e <= SUCCESS_RADIUS_M);
        Self {
            approach: v.stage_succeeded("approach"),
            pick: v.stage_succeeded("lift") || v.stage_succeeded("pick"),
            place,
            // The executive's verdict is from the object state it was given (perceived, with perception): the
            // trial succeeds only where the backend's own final pose agrees.
            success: v.success && place,
            object_error_m,
            object_tilt_deg: v.backend_object_tilt_deg,
            stage_errors,
            wall_s: Some(v.wall_s),
        }
    }
}

/// One trial: `kino demo --json` (through the CLI binary `kino`) with `layout` on the setup's backend.
/// A demo that prints no summary counts as failed at every stage.
pub fn run_trial(kino: &Path, setup: TrialSetup, layout: Layout, run_dir: &Path) -> TrialResult {
    match demo_subprocess(kino, &trial_args(setup, layout), run_dir) {
        Ok(v) => TrialResult::of(&v),
        Err(e) => {
            eprintln!("kino eval: trial failed: {e}");
            TrialResult::failed()
        }
    }
}

/// The `kino demo` arguments of one trial.
pub fn trial_args(setup: TrialSetup, layout: Layout) -> Vec<String> {
    let (o, t) = (layout.object, layout.target);
    let sim = setup.sim.name();
    let mut args = vec![
        "--object".to_string(),
        setup.object.name().into(),
        "--sim".into(),
        sim.into(),
        // One argument each with `=`: a negative coordinate would read as a flag.
        format!("--object-at={},{}", o[0], o[1]),
        format!("--target={},{}", t[0], t[1]),
    ];
    if !setup.record {
        args.push("--no-record".into());
    }
    if setup.perception {
        args.push("--perception".into());
    }
    let timeout = setup
        .timeout_s
        .or(setup.perception.then_some(PERCEPTION_TIMEOUT_S));
    if let Some(t) = timeout {
        args.push(format!("--timeout-s={t}"));
    }
    args
}

/// Stage success rates over the trials.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Rates {
    pub approach: f64,
    pub pick: f64,
    pub place: f64,
    pub end_to_end: f64,
    /// End-to-end successes that also left the object standing upright (tilt under [`UPRIGHT_DEG`] by the
    /// backend's pose; the paper's success is by position only, and a box put down on its side counts there).
    pub end_to_end_upright: f64,
    /// Trials whose object started within the success radius of the target (done before it began), and the
    /// end-to-end rate over the others: the trials in which the object had to be moved.
    pub done_at_start: usize,
    pub end_to_end_when_moved: f64,
}

/// An object tilted less than this from upright stands upright, degrees.
pub const UPRIGHT_DEG: f64 = 5.0;

/// One line of the results table.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRow {
    pub trial: usize,
    pub object: [f64; 2],
    pub target: [f64; 2],
    pub success: bool,
    pub object_error_m: Option<f64>,
    pub object_tilt_deg: Option<f64>,
    pub wall_s: Option<f64>,
}

/// Table II: one stage's mean goal-reaching errors over the trials where it succeeded.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageErrorRow {
    pub stage: &'static str,
    /// Trials in which the stage succeeded (the means are over these).
    pub trials: usize,
    pub root_err_m: Option<f64>,
    pub joint_rmse_rad: Option<f64>,
    pub object_err_m: Option<f64>,
}

/// The trials so far, and their rates.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    pub rows: Vec<TrialRow>,
    counts: [usize; 5],
    /// Trials done at start, and the successes among the others.
    done_at_start: usize,
    moved_successes: usize,
    /// Per Table II stage: trials, and per error the sum and count of the values present.
    errors: [(usize, [(f64, usize); 3]); 5],
}

impl Tally {
    pub fn add(&mut self, layout: Layout, r: &TrialResult) {
        let trial = self.rows.len();
        self.add_numbered(trial, layout, r);
    }

    /// [`Tally::add`] with the trial's own number (a run that starts inside a seed's sequence).
    pub fn add_numbered(&mut self, trial: usize, layout: Layout, r: &TrialResult) {
        for (c, ok) in self.counts.iter_mut().zip([
            r.approach,
            r.pick,
            r.place,
            r.success,
            r.success_upright(),
        ]) {
            *c += ok as usize;
        }
        if layout.done_at_start() {
            self.done_at_start += 1;
        } else {
            self.moved_successes += r.success as usize;
        }
        self.rows.push(TrialRow {
            trial,
            object: layout.object,
            target: layout.target,
            success: r.success,
            object_error_m: r.object_error_m,
            object_tilt_deg: r.object_tilt_deg,
            wall_s: r.wall_s,
        });
        for (acc, e) in self.errors.iter_mut().zip(r.stage_errors) {
            let Some(e) = e else { continue };
            acc.0 += 1;
            for (sum, v) in acc.1.iter_mut().zip(e) {
                if let Some(v) = v.filter(|v| v.is_finite()) {
                    sum.0 += v;
                    sum.1 += 1;
                }
            }
        }
    }

    /// Table II: the mean errors per stage.
    pub fn stage_errors(&self) -> Vec<StageErrorRow> {
        let mean = |(s, n): (f64, usize)| (n > 0).then(|| s / n as f64);
        TABLE_II_STAGES
            .iter()
            .zip(self.errors)
            .map(|(stage, (trials, e))| StageErrorRow {
                stage,
                trials,
                root_err_m: mean(e[0]),
                joint_rmse_rad: mean(e[1]),
                object_err_m: mean(e[2]),
            })
            .collect()
    }

    /// Rates over `n` trials (at least one, so that no trials give zeros).
    pub fn rates(&self, n: usize) -> Rates {
        let n = n.max(1) as f64;
        let [a, p, l, e, u] = self.counts.map(|c| c as f64 / n);
        let moved = (n - self.done_at_start as f64).max(1.0);
        Rates {
            approach: a,
            pick: p,
            place: l,
            end_to_end: e,
            end_to_end_upright: u,
            done_at_start: self.done_at_start,
            end_to_end_when_moved: self.moved_successes as f64 / moved,
        }
    }
}

/// `kino eval --json`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub trials: usize,
    /// The backend the trials ran on: `kinematic` or `mujoco`.
    pub sim: &'static str,
    /// Table I: stage and end-to-end success rates.
    pub success: Rates,
    /// Table II: mean goal-reaching errors per stage.
    pub stage_errors: Vec<StageErrorRow>,
    pub results: Vec<TrialRow>,
    pub note: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<map::MapSummary>,
}

/// `trials` random trials from `seed`, starting at the sequence's trial `first` (to rerun one trial of a longer
/// evaluation alone: trial numbers are the sequence's); `progress` sees each as it ends, with its run directory.
pub fn run_random(
    kino: &Path,
    setup: TrialSetup,
    trials: usize,
    seed: u64,
    first: usize,
    mut progress: impl FnMut(usize, Layout, &TrialResult, &Path),
) -> EvalReport {
    let mut tally = Tally::default();
    for (trial, layout) in Layouts::new(seed).enumerate().skip(first).take(trials) {
        let run_dir =
            std::env::temp_dir().join(format!("kino-eval-{}-{trial}", std::process::id()));
        let r = run_trial(kino, setup, layout, &run_dir);
        progress(trial, layout, &r, &run_dir);
        tally.add_numbered(trial, layout, &r);
    }
    tally.report(trials, setup.sim)
}

impl Tally {
    /// The summary of `trials` trials on `sim`.
    pub fn report(self, trials: usize, sim: Backend) -> EvalReport {
        EvalReport {
            trials,
            sim: sim.name(),
            success: self.rates(trials),
            stage_errors: self.stage_errors(),
            results: self.rows,
            note: note(sim),
            map: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_reproducible_from_the_seed_and_lie_in_the_papers_ranges() {
        let a: Vec<Layout> = Layouts::new(7).take(200).collect();
        let b: Vec<Layout> = Layouts::new(7).take(200).collect();
        assert_eq!(a, b);
        assert_ne!(a, Layouts::new(8).take(200).collect::<Vec<_>>());
        for l in &a {
            let d = l.object[0].hypot(l.object[1]);
            assert!((0.5..2.3).contains(&d), "{l:?}");
            assert!(l.object[1].atan2(l.object[0]).abs() < 0.6, "{l:?}");
            let td = (l.target[0] - l.object[0]).hypot(l.target[1] - l.object[1]);
            assert!((0.2 - 1e-12..2.0 + 1e-12).contains(&td), "{l:?}");
        }
    }

    #[test]
    fn a_trial_with_a_negative_coordinate_passes_it_as_a_value_not_a_flag() {
        // Trial 16 of `kino eval --sim mujoco --trials 20` (seed 1) failed as "unexpected argument '-0'".
        let a = trial_args(
            TrialSetup {
                object: Object::Box,
                sim: Backend::Mujoco,
                record: false,
                perception: false,
                timeout_s: None,
            },
            Layout {
                object: [1.28, -0.25],
                target: [-0.31, 0.54],
            },
        );
        assert!(a.iter().any(|s| s == "--object-at=1.28,-0.25"), "{a:?}");
        assert!(a.iter().any(|s| s == "--target=-0.31,0.54"), "{a:?}");
        assert!(!a.iter().any(|s| s.starts_with("-0")), "{a:?}");
        assert!(a.windows(2).any(|w| w == ["--sim", "mujoco"]), "{a:?}");
        assert!(a.iter().any(|s| s == "--no-record"), "{a:?}");
        assert!(!a.iter().any(|s| s.starts_with("--timeout-s")), "{a:?}");
    }

    #[test]
    fn a_perception_trial_ends_at_its_own_timeout_unless_one_is_given() {
        let layout = Layout {
            object: [1.0, 0.0],
            target: [2.0, 0.0],
        };
        let mut setup = TrialSetup {
            object: Object::Box,
            sim: Backend::Mujoco,
            record: false,
            perception: true,
            timeout_s: None,
        };
        let a = trial_args(setup, layout);
        assert!(a.iter().any(|s| s == "--perception"), "{a:?}");
        assert!(a.iter().any(|s| s == "--timeout-s=240"), "{a:?}");
        setup.timeout_s = Some(90.0);
        let a = trial_args(setup, layout);
        assert!(a.iter().any(|s| s == "--timeout-s=90"), "{a:?}");
        assert_eq!(a.iter().filter(|s| s.starts_with("--timeout-s")).count(), 1);
    }

    fn report(success: bool, perceived_m: f64, backend_m: Option<f64>) -> DemoReport {
        DemoReport {
            instruction: "Pick up the box and place it at the target.".into(),
            object: "box".into(),
            backend: "mujoco".into(),
            robot: None,
            fell: Some(false),
            pelvis_min_m: None,
            object_lift_max_m: None,
            root_error_m: None,
            video: None,
            task_complete: success,
            success,
            object_error_m: Some(perceived_m),
            success_radius_m: SUCCESS_RADIUS_M,
            recording: None,
            keyframes: Vec::new(),
            planner: crate::report::DemoPlanner {
                kind: "builtin".into(),
                requests: 7,
                p50_ms: 0.1,
                max_ms: 0.2,
                invalid_replies: 0,
                failures: 0,
                fallback_used: false,
            },
            control: None,
            resumes: 0,
            invalid_commands: Some(0),
            object_source: "perception".into(),
            backend_object_error_m: backend_m,
            backend_object_lift_max_m: None,
            backend_object_tilt_deg: Some(1.0),
            wall_s: 50.0,
            run_dir: String::new(),
        }
    }

    #[test]
    fn a_trial_succeeds_only_where_the_backends_own_object_pose_agrees_with_the_executive() {
        // Perceived 0.1 m from the target, but the physics has the box 0.45 m away: a miss.
        let r = TrialResult::of(&report(true, 0.1, Some(0.45)));
        assert!(!r.success && !r.place, "{r:?}");
        assert_eq!(r.object_error_m, Some(0.45));
        // Both agree: a success, with the backend's figure.
        let r = TrialResult::of(&report(true, 0.3, Some(0.12)));
        assert!(r.success && r.place);
        assert_eq!(r.object_error_m, Some(0.12));
        // The executive gave up although the box lies within the radius: not a success (the robot's part failed).
        let r = TrialResult::of(&report(false, 0.1, Some(0.1)));
        assert!(!r.success && r.place);
    }

    #[test]
    fn rates_count_each_stage_over_the_trials() {
        let mut t = Tally::default();
        let l = Layout {
            object: [1.0, 0.0],
            target: [2.0, 0.0],
        };
        let ok = TrialResult {
            approach: true,
            pick: true,
            place: true,
            success: true,
            object_error_m: Some(0.1),
            object_tilt_deg: Some(1.0),
            stage_errors: [Some([Some(0.05), Some(0.1), None]); 5],
            wall_s: Some(12.0),
        };
        t.add(l, &ok);
        // Within the paper's radius but on its side: a success, not an upright one.
        t.add(
            l,
            &TrialResult {
                object_tilt_deg: Some(89.0),
                ..ok
            },
        );
        t.add(
            l,
            &TrialResult {
                pick: false,
                place: false,
                success: false,
                ..ok
            },
        );
        let r = t.rates(4);
        assert_eq!(
            (r.approach, r.pick, r.place, r.end_to_end),
            (0.75, 0.5, 0.5, 0.5)
        );
        assert_eq!(r.end_to_end_upright, 0.25);
        assert_eq!((r.done_at_start, r.end_to_end_when_moved), (0, 0.5));
        // A box that starts 0.25 m from the target is a success before the task begins; the rate of the trials
        // that had to move it leaves it out.
        let near = Layout {
            object: [1.0, 0.0],
            target: [1.25, 0.0],
        };
        assert!(near.done_at_start() && !l.done_at_start());
        t.add(near, &ok);
        let r = t.rates(5);
        assert_eq!((r.done_at_start, r.end_to_end), (1, 0.6));
        assert_eq!(r.end_to_end_when_moved, 0.5);
        assert_eq!(t.rows[1].trial, 1);
        assert_eq!(Tally::default().rates(0), Rates::default());
        // Table II: means over the trials where the stage succeeded; an error no trial reported stays absent.
        let e = t.stage_errors();
        assert_eq!(e.len(), TABLE_II_STAGES.len());
        assert_eq!(e[0].stage, "approach");
        assert_eq!(e[0].trials, 4);
        assert!((e[0].root_err_m.unwrap() - 0.05).abs() < 1e-12);
        assert!((e[0].joint_rmse_rad.unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(e[0].object_err_m, None);
    }
}
