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
use crate::scenario::Object;

/// The note every eval summary carries.
pub const NOTE: &str = "on the kinematic plant this measures the planning stack, not a policy";

/// Object start and placement target of one trial (world x, y; m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Layout {
    pub object: [f64; 2],
    pub target: [f64; 2],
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
    pub object_error_m: Option<f64>,
}

/// One trial: `kino demo --json --no-record` (through the CLI binary `kino`) with `layout`. A demo that prints no
/// summary counts as failed at every stage.
pub fn run_trial(kino: &Path, object: Object, layout: Layout, run_dir: &Path) -> TrialResult {
    let (o, t) = (layout.object, layout.target);
    let args = [
        "--object".to_string(),
        object.name().into(),
        "--object-at".into(),
        format!("{},{}", o[0], o[1]),
        "--target".into(),
        format!("{},{}", t[0], t[1]),
    ];
    match demo_subprocess(kino, &args, run_dir) {
        Ok(v) => TrialResult {
            approach: v.stage_succeeded("approach"),
            pick: v.stage_succeeded("lift") || v.stage_succeeded("pick"),
            place: v.object_error_m.is_some_and(|e| e <= SUCCESS_RADIUS_M),
            success: v.success,
            object_error_m: v.object_error_m,
        },
        Err(e) => {
            eprintln!("kino eval: trial failed: {e}");
            TrialResult {
                approach: false,
                pick: false,
                place: false,
                success: false,
                object_error_m: None,
            }
        }
    }
}

/// Stage success rates over the trials.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Rates {
    pub approach: f64,
    pub pick: f64,
    pub place: f64,
    pub end_to_end: f64,
}

/// One line of the results table.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRow {
    pub trial: usize,
    pub object: [f64; 2],
    pub target: [f64; 2],
    pub success: bool,
    pub object_error_m: Option<f64>,
}

/// The trials so far, and their rates.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    pub rows: Vec<TrialRow>,
    counts: [usize; 4],
}

impl Tally {
    pub fn add(&mut self, layout: Layout, r: &TrialResult) {
        for (c, ok) in self
            .counts
            .iter_mut()
            .zip([r.approach, r.pick, r.place, r.success])
        {
            *c += ok as usize;
        }
        self.rows.push(TrialRow {
            trial: self.rows.len(),
            object: layout.object,
            target: layout.target,
            success: r.success,
            object_error_m: r.object_error_m,
        });
    }

    /// Rates over `n` trials (at least one, so that no trials give zeros).
    pub fn rates(&self, n: usize) -> Rates {
        let n = n.max(1) as f64;
        let [a, p, l, e] = self.counts.map(|c| c as f64 / n);
        Rates {
            approach: a,
            pick: p,
            place: l,
            end_to_end: e,
        }
    }
}

/// `kino eval --json`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub trials: usize,
    pub success: Rates,
    pub results: Vec<TrialRow>,
    pub note: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<map::MapSummary>,
}

/// `trials` random trials from `seed`; `progress` sees each as it ends.
pub fn run_random(
    kino: &Path,
    object: Object,
    trials: usize,
    seed: u64,
    mut progress: impl FnMut(usize, Layout, &TrialResult),
) -> EvalReport {
    let mut tally = Tally::default();
    for (trial, layout) in Layouts::new(seed).take(trials).enumerate() {
        let run_dir =
            std::env::temp_dir().join(format!("kino-eval-{}-{trial}", std::process::id()));
        let r = run_trial(kino, object, layout, &run_dir);
        progress(trial, layout, &r);
        tally.add(layout, &r);
    }
    EvalReport {
        trials,
        success: tally.rates(trials),
        results: tally.rows,
        note: NOTE,
        map: None,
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
        };
        t.add(l, &ok);
        t.add(
            l,
            &TrialResult {
                pick: false,
                place: false,
                success: false,
                ..ok
            },
        );
        let r = t.rates(2);
        assert_eq!(
            (r.approach, r.pick, r.place, r.end_to_end),
            (1.0, 0.5, 0.5, 0.5)
        );
        assert_eq!(t.rows[1].trial, 1);
        assert_eq!(Tally::default().rates(0), Rates::default());
    }
}
