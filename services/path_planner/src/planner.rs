//! Limits, validation, path choice (arc or Dubins), dense sampling and greedy goal selection.

use crate::arc;
use crate::dubins;
use crate::geom::{angle_diff, Pose2};
use crate::path::{Path, Sample};
use core::f64::consts::PI;

/// Capacity of the goal buffer; a plan needing more goals is refused.
pub const MAX_GOALS: usize = 32;
/// Most dense samples one plan may use (bounds memory for absurd inputs).
pub const MAX_SAMPLES: usize = 1 << 16;
/// Largest accepted |x|, |y| of a pose (m).
pub const MAX_COORD_M: f64 = 1e4;
/// Largest accepted |yaw| (rad): larger values have lost their sub-milliradian digits.
pub const MAX_YAW_RAD: f64 = 1e3;
/// Slack in the goal-selection comparisons, so a sample lying exactly on a limit (up to rounding) counts
/// as within it.
pub const SELECT_EPS: f64 = 1e-9;

/// Tunable limits of the planner (SI units). `Default` gives the paper's values.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Limits {
    /// Largest path curvature (1/m); the Dubins turning radius is its inverse. Paper: 3.
    pub max_curvature: f64,
    /// Arc-length step of the dense sampling (m).
    pub sample_step_m: f64,
    /// Largest accumulated heading change between consecutive goals (rad). Paper: 45°.
    pub max_heading_change_rad: f64,
    /// Largest Euclidean displacement between consecutive goals (m). Paper: 2.
    pub max_displacement_m: f64,
    /// Largest arrival-heading error for which the single arc is used (rad); see [`crate::arc`].
    pub arc_heading_tol_rad: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_curvature: 3.0,
            sample_step_m: 0.02,
            max_heading_change_rad: PI / 4.0,
            max_displacement_m: 2.0,
            arc_heading_tol_rad: 10f64.to_radians(),
        }
    }
}

/// Accepted ranges, inclusive: (name, min, max).
pub const LIMIT_RANGES: [(&str, f64, f64); 5] = [
    ("max_curvature", 0.1, 20.0),
    ("sample_step_m", 1e-3, 0.5),
    // Below 90° the furthest-sample search may stop at the first failing sample (see `select_goals`).
    ("max_heading_change_rad", 1e-3, 85.0 * PI / 180.0),
    ("max_displacement_m", 0.05, 20.0),
    ("arc_heading_tol_rad", 0.0, PI / 4.0),
];

/// Why a plan was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("{field} is not finite ({value})")]
    NonFinite { field: &'static str, value: f64 },
    #[error("{field} = {value} is outside ±{max}")]
    PoseOutOfRange {
        field: &'static str,
        value: f64,
        max: f64,
    },
    #[error("limit {name} = {value} is outside [{min}, {max}]")]
    LimitOutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("limits are inconsistent: {reason}")]
    InconsistentLimits { reason: &'static str },
    #[error("no path from the start to the goal: {reason}")]
    Unreachable { reason: &'static str },
    #[error("path of {length_m} m needs {needed} samples at this step, more than {max}")]
    TooManySamples {
        length_m: f64,
        needed: usize,
        max: usize,
    },
    #[error("path of {length_m} m needs more than {max} goals")]
    TooManyGoals { length_m: f64, max: usize },
}

impl Limits {
    fn values(&self) -> [f64; 5] {
        [
            self.max_curvature,
            self.sample_step_m,
            self.max_heading_change_rad,
            self.max_displacement_m,
            self.arc_heading_tol_rad,
        ]
    }

    /// Checks every limit against [`LIMIT_RANGES`] and their mutual consistency.
    pub fn validate(&self) -> Result<(), PlanError> {
        for ((name, min, max), value) in LIMIT_RANGES.iter().zip(self.values()) {
            if !value.is_finite() {
                return Err(PlanError::NonFinite { field: name, value });
            }
            if !(*min..=*max).contains(&value) {
                return Err(PlanError::LimitOutOfRange {
                    name,
                    value,
                    min: *min,
                    max: *max,
                });
            }
        }
        // Every single step must be selectable as a goal, or the greedy walk could not advance.
        if self.sample_step_m > self.max_displacement_m {
            return Err(PlanError::InconsistentLimits {
                reason: "sample_step_m exceeds max_displacement_m",
            });
        }
        if self.sample_step_m * self.max_curvature + self.arc_heading_tol_rad
            > self.max_heading_change_rad
        {
            return Err(PlanError::InconsistentLimits {
                reason: "one sample step (step × curvature) plus arc_heading_tol_rad exceeds max_heading_change_rad",
            });
        }
        Ok(())
    }
}

fn check_pose(p: &Pose2, names: [&'static str; 3]) -> Result<(), PlanError> {
    for (field, value, max) in [
        (names[0], p.x, MAX_COORD_M),
        (names[1], p.y, MAX_COORD_M),
        (names[2], p.yaw, MAX_YAW_RAD),
    ] {
        if !value.is_finite() {
            return Err(PlanError::NonFinite { field, value });
        }
        if value.abs() > max {
            return Err(PlanError::PoseOutOfRange { field, value, max });
        }
    }
    Ok(())
}

/// Checks both poses (finite, within range).
pub fn validate_poses(start: &Pose2, goal: &Pose2) -> Result<(), PlanError> {
    check_pose(start, ["start.x", "start.y", "start.yaw"])?;
    check_pose(goal, ["goal.x", "goal.y", "goal.yaw"])
}

/// The path from `start` to `goal`: the tangent arc when the rule of [`crate::arc`] accepts it,
/// otherwise the shortest Dubins path with radius 1/`max_curvature`. Inputs are validated.
pub fn plan_path(start: &Pose2, goal: &Pose2, limits: &Limits) -> Result<Path, PlanError> {
    limits.validate()?;
    validate_poses(start, goal)?;
    plan_path_unchecked(start, goal, limits)
}

#[inline]
fn plan_path_unchecked(start: &Pose2, goal: &Pose2, limits: &Limits) -> Result<Path, PlanError> {
    if let Some(p) = arc::accepted(
        start,
        goal,
        limits.max_curvature,
        limits.arc_heading_tol_rad,
    ) {
        return Ok(p);
    }
    let p = dubins::shortest(start, goal, 1.0 / limits.max_curvature).ok_or(
        PlanError::Unreachable {
            reason: "no Dubins word has a solution",
        },
    )?;
    if !p.length().is_finite() {
        return Err(PlanError::Unreachable {
            reason: "Dubins path length is not finite",
        });
    }
    Ok(Path::from_dubins_with_curvature(&p, limits.max_curvature))
}

/// Goals in a fixed-capacity buffer: poses in the world frame, the last one the target exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goals {
    poses: [Pose2; MAX_GOALS],
    sample_index: [u32; MAX_GOALS],
    len: usize,
}

impl Goals {
    const fn new() -> Self {
        Self {
            poses: [Pose2::new(0.0, 0.0, 0.0); MAX_GOALS],
            sample_index: [0; MAX_GOALS],
            len: 0,
        }
    }

    pub fn as_slice(&self) -> &[Pose2] {
        &self.poses[..self.len]
    }

    /// For each goal, the index of the dense sample it was taken from.
    pub fn sample_indices(&self) -> &[u32] {
        &self.sample_index[..self.len]
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Greedy goal selection over dense `samples` (the first is the start, the last the target).
///
/// From each selected goal, the next goal is the furthest later sample whose accumulated heading change
/// (difference of `turn`) is ≤ `max_heading_change_rad` and whose distance from the goal is
/// ≤ `max_displacement_m`. The scan stops at the first sample that breaks a rule, which is the furthest
/// valid one because past that point no sample can satisfy both again: `turn` never decreases, and
/// while the heading has changed by less than 90° all tangents make an acute angle with each other, so
/// the distance from the goal grows strictly along the path (d/ds |p(s) − p₀|² = 2 t(s)·∫t > 0). The
/// tests check this claim against a brute-force search.
///
/// Returned goals: every selected sample's pose with yaw wrapped to (−π, π], except the last, which is
/// `target` bit for bit.
pub fn select_goals(
    samples: &[Sample],
    target: &Pose2,
    limits: &Limits,
) -> Result<Goals, PlanError> {
    let mut goals = Goals::new();
    let last = samples.len().saturating_sub(1);
    let max_turn = limits.max_heading_change_rad + SELECT_EPS;
    let max_d = limits.max_displacement_m + SELECT_EPS;
    let max_d_sq = max_d * max_d;
    let mut g = 0usize;
    while g < last {
        let gp = samples[g];
        let mut j = g + 1;
        while j <= last {
            let s = &samples[j];
            let dx = s.pose.x - gp.pose.x;
            let dy = s.pose.y - gp.pose.y;
            if s.turn - gp.turn > max_turn || dx * dx + dy * dy > max_d_sq {
                break;
            }
            j += 1;
        }
        let pick = j - 1;
        if pick == g {
            // Unreachable with validated limits (one step always fits); kept as a typed refusal.
            return Err(PlanError::InconsistentLimits {
                reason: "a single sample step breaks a goal rule",
            });
        }
        if goals.len == MAX_GOALS {
            return Err(PlanError::TooManyGoals {
                length_m: samples[last].s,
                max: MAX_GOALS,
            });
        }
        goals.poses[goals.len] = if pick == last {
            *target
        } else {
            samples[pick].pose.wrapped()
        };
        goals.sample_index[goals.len] = pick as u32;
        goals.len += 1;
        g = pick;
    }
    Ok(goals)
}

/// A finished plan: the path and its goals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    pub path: Path,
    pub goals: Goals,
}

/// A planner with fixed limits and a reusable sample buffer: after the first plans have grown the
/// buffer, planning allocates nothing.
#[derive(Clone, Debug)]
pub struct Planner {
    limits: Limits,
    samples: Vec<Sample>,
}

impl Planner {
    pub fn new(limits: Limits) -> Result<Self, PlanError> {
        limits.validate()?;
        Ok(Self {
            limits,
            samples: Vec::with_capacity(1024),
        })
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Replaces the limits (validated; on error the old ones stay), keeping the sample buffer.
    pub fn set_limits(&mut self, limits: Limits) -> Result<(), PlanError> {
        limits.validate()?;
        self.limits = limits;
        Ok(())
    }

    /// The dense samples of the last successful plan (the last one replaced by the target pose).
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// Path, dense samples and goals from `start` to `goal`.
    pub fn plan(&mut self, start: &Pose2, goal: &Pose2) -> Result<Plan, PlanError> {
        validate_poses(start, goal)?;
        let path = plan_path_unchecked(start, goal, &self.limits)?;
        let step = self.limits.sample_step_m;
        let needed = path.sample_count(step);
        if needed > MAX_SAMPLES {
            return Err(PlanError::TooManySamples {
                length_m: path.length(),
                needed,
                max: MAX_SAMPLES,
            });
        }
        path.sample_into(step, &mut self.samples);
        // The path ends at the target position; its arrival yaw may differ from the target's (an arc
        // within the heading tolerance). The last sample becomes the target, and that final turn in
        // place counts as heading change.
        let end = self
            .samples
            .last_mut()
            .expect("sample_into yields at least two samples");
        let residual = angle_diff(goal.yaw, end.pose.yaw);
        *end = Sample {
            pose: Pose2 {
                x: goal.x,
                y: goal.y,
                yaw: end.pose.yaw + residual,
            },
            s: end.s,
            turn: end.turn + residual.abs(),
        };
        let goals = select_goals(&self.samples, goal, &self.limits)?;
        Ok(Plan { path, goals })
    }
}

/// One-shot convenience: validate, plan, sample and select with a fresh buffer.
pub fn plan(start: &Pose2, goal: &Pose2, limits: &Limits) -> Result<Plan, PlanError> {
    Planner::new(*limits)?.plan(start, goal)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::PathKind;

    #[test]
    fn default_limits_are_the_papers_and_valid() {
        let l = Limits::default();
        assert_eq!(l.max_curvature, 3.0);
        assert_eq!(l.max_displacement_m, 2.0);
        assert!((l.max_heading_change_rad - 45f64.to_radians()).abs() < 1e-15);
        l.validate().unwrap();
    }

    #[test]
    fn out_of_range_and_non_finite_limits_are_refused_with_their_name() {
        let bad = [
            (
                Limits {
                    max_curvature: 0.0,
                    ..Default::default()
                },
                "max_curvature",
            ),
            (
                Limits {
                    max_curvature: f64::NAN,
                    ..Default::default()
                },
                "max_curvature",
            ),
            (
                Limits {
                    sample_step_m: -0.1,
                    ..Default::default()
                },
                "sample_step_m",
            ),
            (
                Limits {
                    max_heading_change_rad: 2.0,
                    ..Default::default()
                },
                "max_heading_change_rad",
            ),
            (
                Limits {
                    max_displacement_m: f64::INFINITY,
                    ..Default::default()
                },
                "max_displacement_m",
            ),
        ];
        for (l, name) in bad {
            let e = l.validate().unwrap_err();
            assert!(e.to_string().contains(name), "{e}");
            assert!(plan(&Pose2::default(), &Pose2::new(1.0, 0.0, 0.0), &l).is_err());
        }
        let e = Limits {
            sample_step_m: 0.5,
            max_displacement_m: 0.1,
            ..Default::default()
        }
        .validate();
        assert!(
            matches!(e, Err(PlanError::InconsistentLimits { .. })),
            "{e:?}"
        );
    }

    #[test]
    fn nan_and_huge_poses_are_refused_naming_the_field() {
        let l = Limits::default();
        let e = plan(
            &Pose2::new(0.0, f64::NAN, 0.0),
            &Pose2::new(1.0, 0.0, 0.0),
            &l,
        )
        .unwrap_err();
        assert!(
            matches!(e, PlanError::NonFinite { field: "start.y", value } if value.is_nan()),
            "{e:?}"
        );
        assert!(e.to_string().contains("start.y"));
        let e = plan(&Pose2::default(), &Pose2::new(0.0, 0.0, f64::INFINITY), &l).unwrap_err();
        assert!(e.to_string().contains("goal.yaw"), "{e}");
        let e = plan(&Pose2::default(), &Pose2::new(2e4, 0.0, 0.0), &l).unwrap_err();
        assert!(
            matches!(
                e,
                PlanError::PoseOutOfRange {
                    field: "goal.x",
                    ..
                }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn a_straight_goal_ahead_gives_two_metre_goals_ending_at_the_target() {
        let t = Pose2::new(5.0, 0.0, 0.0);
        let p = plan(&Pose2::default(), &t, &Limits::default()).unwrap();
        assert_eq!(p.path.kind, PathKind::Arc);
        let g = p.goals.as_slice();
        assert_eq!(g.len(), 3);
        assert!((g[0].x - 2.0).abs() < 1e-9 && (g[1].x - 4.0).abs() < 1e-9);
        assert_eq!(g[2], t);
    }

    #[test]
    fn a_goal_at_the_start_gives_the_target_as_the_only_goal() {
        let t = Pose2::new(1.0, 2.0, 0.3);
        let p = plan(&t, &t, &Limits::default()).unwrap();
        assert_eq!(p.path.length(), 0.0);
        assert_eq!(p.goals.as_slice(), &[t]);
    }

    #[test]
    fn a_goal_behind_uses_dubins_and_still_ends_at_the_target() {
        let t = Pose2::new(-1.0, 0.0, core::f64::consts::PI);
        let p = plan(&Pose2::default(), &t, &Limits::default()).unwrap();
        assert!(matches!(p.path.kind, PathKind::Dubins(_)));
        assert!(
            p.goals.len() >= 4,
            "at least 180° of turning in 45° steps: {:?}",
            p.goals
        );
        assert_eq!(*p.goals.as_slice().last().unwrap(), t);
    }

    #[test]
    fn a_path_needing_more_than_the_goal_capacity_is_refused() {
        let e = plan(
            &Pose2::default(),
            &Pose2::new(70.0, 0.0, 0.0),
            &Limits::default(),
        )
        .unwrap_err();
        assert!(
            matches!(e, PlanError::TooManyGoals { max: MAX_GOALS, .. }),
            "{e:?}"
        );
    }

    #[test]
    fn a_path_needing_too_many_samples_is_refused_before_sampling() {
        let l = Limits {
            sample_step_m: 1e-3,
            ..Default::default()
        };
        let e = plan(&Pose2::default(), &Pose2::new(100.0, 0.0, 0.0), &l).unwrap_err();
        assert!(matches!(e, PlanError::TooManySamples { .. }), "{e:?}");
    }
}
