//! Saliency keyframe extraction (paper, "Keyframe Sampling for Policy Training").
//!
//! Stages, each kept in [`Extraction`] for inspection and plotting (frames are 0-based; the paper's 1 and T are
//! frames `0` and `T − 1`):
//! 1. Γ(t) = Σ_j ‖p̈_j(t)‖ over the selected bodies, p̈ by second differences at the clip's rate
//!    ([`Extraction::gamma_raw`]).
//! 2. LPF[Γ]: zero-phase Butterworth low-pass ([`Extraction::gamma_filtered`]).
//! 3. P_Γ: local maxima of LPF[Γ] over the neighbourhood N = ±`neighbourhood_s` that reach
//!    `min_peak_fraction` × max LPF[Γ] ([`Extraction::candidates`]).
//! 4. Periodic-leg filter → P̃_Γ ([`Extraction::after_leg_filter`]): left and right leg acceleration profiles
//!    a_L, a_R (Σ‖p̈‖ over each leg's bodies, low-passed like Γ). Around each candidate t, in the window
//!    W = t ± `leg_window_s` (shifted to stay inside the clip near its ends):
//!    - periodicity P(t) = max over lags τ in `stride_period_s` of ½ (r_LL(τ) + r_RR(τ)),
//!    - phase similarity S(t) = max over |τ| in `step_lag_s` of r_LR(τ) (the legs do the same thing half a
//!      stride apart), against the in-phase similarity S₀(t) = r_LR(0),
//!    - leg share D(t) = (a_L + a_R)(t) / LPF[Γ](t) (how much of this peak the legs make),
//!
//!    with r the Pearson correlation over the overlap inside W. A candidate is removed when it is dominated by
//!    regularly alternating leg motion: P ≥ `periodicity_min`, S ≥ `phase_similarity_min`, S > S₀ and
//!    D ≥ `leg_share_min` ([`LegScores`] keeps the numbers).
//! 5. Object events P_o: local maxima of |LPF[z̈_o]| (the object's vertical acceleration) over
//!    ±`object_neighbourhood_s` that reach `object_accel_min` and `object_accel_rel_min` × the largest such peak;
//!    T_o: the first frame where the object is more than
//!    `object_move_threshold_m` from where it started.
//! 6. P_r = {t ∈ P̃_Γ | t ≤ T_o or ∃ s ∈ P_o, |t − s| ≤ δ}; P_o^new = {s ∈ P_o | ∀ t ∈ P_r, |s − t| > δ};
//!    P_salient = {0, T − 1} ∪ P_r ∪ P_o^new. Without an object, P_o = ∅, T_o = ∞, so P_r = P̃_Γ.
//!
//! The paper gives no numbers for the filter, N, δ or the leg-filter thresholds; the defaults of
//! [`SaliencyParams`] are ours, chosen on the box clip and documented per field.

use serde::{Deserialize, Serialize};

use crate::bodies::{
    tracks_from_clip, BodiesError, BodyKinematics, BodyTracks, DEFAULT_BODIES, DEFAULT_LEFT_LEG,
    DEFAULT_RIGHT_LEG,
};
use crate::clip::Clip;
use crate::signal::{lagged_correlation, local_maxima, lowpass_zero_phase, second_difference};

/// Every parameter of the extraction, with its default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SaliencyParams {
    /// Bodies j of Γ(t). Default: BeyondMimic's 14 tracked bodies ([`DEFAULT_BODIES`]).
    pub bodies: Vec<String>,
    /// Bodies of the left / right leg profile. Default: hip-roll, knee, ankle-roll links of each side.
    pub left_leg: Vec<String>,
    pub right_leg: Vec<String>,
    /// Low-pass cutoff for Γ and the leg profiles, Hz. Default 3.0: keeps step-rate structure (≈ 2 Hz), removes
    /// the frame-to-frame noise that second differences amplify.
    pub lpf_cutoff_hz: f64,
    /// Butterworth order of each pass (the zero-phase filter runs forward and backward). Default 2.
    pub lpf_order: usize,
    /// Half-width of the neighbourhood N for local maxima, s. Default 0.2.
    pub neighbourhood_s: f64,
    /// Local maxima below this fraction of the clip's largest LPF[Γ] are not candidates. Default 0.1. (Our
    /// addition: in still phases the filter's ringing and retargeting noise make tiny maxima of no meaning.)
    pub min_peak_fraction: f64,
    /// Half-width of the leg-filter window around a candidate, s. Default 1.0 (about one stride each side).
    pub leg_window_s: f64,
    /// Lags searched for the stride periodicity, s. Default [0.6, 1.4] (human/G1 strides ≈ 0.8–1.2 s).
    pub stride_period_s: [f64; 2],
    /// Lags searched for left/right phase similarity, s. Default [0.2, 0.7] (about half a stride).
    pub step_lag_s: [f64; 2],
    /// Thresholds of the leg filter (see the module doc). Defaults 0.5, 0.5, 0.5.
    pub periodicity_min: f64,
    pub phase_similarity_min: f64,
    pub leg_share_min: f64,
    /// Low-pass cutoff of the object's vertical acceleration, Hz. Default 3.0.
    pub object_lpf_cutoff_hz: f64,
    /// Neighbourhood half-width for object-acceleration peaks, s. Default 0.2.
    pub object_neighbourhood_s: f64,
    /// Smallest |z̈_o| peak that counts as an object event, m/s². Default 0.5 (above differentiation noise).
    pub object_accel_min: f64,
    /// ... and as a fraction of the clip's largest |z̈_o| peak. Default 0.5: the bounces of a carried object
    /// (≈ 1.2–1.4 m/s² in the box clip) stay below half of the lift and set-down peaks (2–3 m/s²).
    pub object_accel_rel_min: f64,
    /// Displacement from the start pose after which the object "moves" (T_o), m. Default 0.01.
    pub object_move_threshold_m: f64,
    /// Temporal tolerance δ between robot and object events, s. Default 0.2.
    pub delta_s: f64,
}

impl Default for SaliencyParams {
    fn default() -> Self {
        SaliencyParams {
            bodies: DEFAULT_BODIES.iter().map(|s| s.to_string()).collect(),
            left_leg: DEFAULT_LEFT_LEG.iter().map(|s| s.to_string()).collect(),
            right_leg: DEFAULT_RIGHT_LEG.iter().map(|s| s.to_string()).collect(),
            lpf_cutoff_hz: 3.0,
            lpf_order: 2,
            neighbourhood_s: 0.2,
            min_peak_fraction: 0.1,
            leg_window_s: 1.0,
            stride_period_s: [0.6, 1.4],
            step_lag_s: [0.2, 0.7],
            periodicity_min: 0.5,
            phase_similarity_min: 0.5,
            leg_share_min: 0.5,
            object_lpf_cutoff_hz: 3.0,
            object_neighbourhood_s: 0.2,
            object_accel_min: 0.5,
            object_accel_rel_min: 0.5,
            object_move_threshold_m: 0.01,
            delta_s: 0.2,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SaliencyError {
    #[error(transparent)]
    Bodies(#[from] BodiesError),
    #[error("leg body {0:?} is not among the bodies of Γ")]
    LegBodyNotTracked(String),
    #[error("invalid parameter {name}: {why}")]
    Param { name: &'static str, why: String },
    #[error("clip has {0} frames; extraction needs at least 3")]
    TooShort(usize),
}

/// Leg-filter numbers for one candidate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LegScores {
    pub frame: usize,
    pub periodicity: f64,
    pub phase_similarity: f64,
    pub in_phase_similarity: f64,
    pub leg_share: f64,
    pub removed: bool,
}

/// Object stages.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectStages {
    /// Object height, m.
    pub height: Vec<f64>,
    /// LPF of the vertical acceleration, m/s².
    pub accel_filtered: Vec<f64>,
    /// P_o.
    pub events: Vec<usize>,
    /// T_o (frame), `None` if the object never moves.
    pub t_o: Option<usize>,
}

/// Every stage of one extraction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Extraction {
    pub fps: f64,
    pub frames: usize,
    pub gamma_raw: Vec<f64>,
    pub gamma_filtered: Vec<f64>,
    pub leg_left: Vec<f64>,
    pub leg_right: Vec<f64>,
    /// P_Γ.
    pub candidates: Vec<usize>,
    pub leg_scores: Vec<LegScores>,
    /// P̃_Γ.
    pub after_leg_filter: Vec<usize>,
    pub object: Option<ObjectStages>,
    /// P_r.
    pub retained: Vec<usize>,
    /// P_o^new.
    pub object_new: Vec<usize>,
    /// P_salient, sorted.
    pub salient: Vec<usize>,
}

impl SaliencyParams {
    fn validate(&self) -> Result<(), SaliencyError> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SaliencyError::Param {
                    name,
                    why: format!("{v} must be > 0"),
                })
            }
        };
        pos("lpf_cutoff_hz", self.lpf_cutoff_hz)?;
        pos("object_lpf_cutoff_hz", self.object_lpf_cutoff_hz)?;
        pos("leg_window_s", self.leg_window_s)?;
        let non_negative = [
            self.neighbourhood_s,
            self.object_neighbourhood_s,
            self.delta_s,
            self.min_peak_fraction,
        ];
        if non_negative.iter().any(|v| v.is_nan() || *v < 0.0) {
            return Err(SaliencyError::Param {
                name: "neighbourhood_s/object_neighbourhood_s/delta_s/min_peak_fraction",
                why: "must be ≥ 0".into(),
            });
        }
        for (name, r) in [
            ("stride_period_s", self.stride_period_s),
            ("step_lag_s", self.step_lag_s),
        ] {
            if r[0].is_nan() || r[0] <= 0.0 || r[1].is_nan() || r[1] < r[0] {
                return Err(SaliencyError::Param {
                    name,
                    why: format!("{r:?} must be 0 < lo ≤ hi"),
                });
            }
        }
        if self.bodies.is_empty() {
            return Err(SaliencyError::Param {
                name: "bodies",
                why: "empty".into(),
            });
        }
        Ok(())
    }
}

fn frames_of(s: f64, fps: f64) -> usize {
    (s * fps).round().max(0.0) as usize
}

/// Σ_j ‖p̈_j(t)‖ over `sel` (indices into the tracks' bodies).
fn acceleration_profile(tracks: &BodyTracks, sel: &[usize], fps: f64) -> Vec<f64> {
    let n = tracks.frames;
    let nb = tracks.bodies.len();
    let mut out = vec![0.0; n];
    if n < 3 {
        return out;
    }
    let k = fps * fps;
    #[allow(clippy::needless_range_loop)] // t indexes three neighbouring frames of `tracks` as well
    for t in 1..n - 1 {
        let mut s = 0.0;
        for &j in sel {
            let (a, b, c) = (
                tracks.pos[(t - 1) * nb + j],
                tracks.pos[t * nb + j],
                tracks.pos[(t + 1) * nb + j],
            );
            let d = [
                a[0] - 2.0 * b[0] + c[0],
                a[1] - 2.0 * b[1] + c[1],
                a[2] - 2.0 * b[2] + c[2],
            ];
            s += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() * k;
        }
        out[t] = s;
    }
    out[0] = out[1];
    out[n - 1] = out[n - 2];
    out
}

/// Max over lags in `[lo, hi]` frames (both signs when `both_signs`) of r(x, y, τ).
fn max_lagged(
    x: &[f64],
    y: &[f64],
    lo: usize,
    hi: usize,
    both_signs: bool,
    min_overlap: usize,
) -> f64 {
    let mut best = f64::NEG_INFINITY;
    let n = x.len();
    for lag in lo.max(1)..=hi {
        if n < lag + min_overlap {
            break;
        }
        best = best.max(lagged_correlation(x, y, lag as isize));
        if both_signs {
            best = best.max(lagged_correlation(x, y, -(lag as isize)));
        }
    }
    if best.is_finite() {
        best
    } else {
        0.0
    }
}

/// Run the whole pipeline on body tracks (and an optional object height trajectory, m).
pub fn extract_tracks(
    tracks: &BodyTracks,
    fps: f64,
    object_pos: Option<&[[f64; 3]]>,
    p: &SaliencyParams,
) -> Result<Extraction, SaliencyError> {
    p.validate()?;
    if !fps.is_finite() || fps <= 0.0 {
        return Err(SaliencyError::Param {
            name: "fps",
            why: format!("{fps} must be > 0"),
        });
    }
    let n = tracks.frames;
    if n < 3 {
        return Err(SaliencyError::TooShort(n));
    }
    let idx = |name: &String| {
        tracks
            .index(name)
            .ok_or_else(|| SaliencyError::LegBodyNotTracked(name.clone()))
    };
    let all: Vec<usize> = p.bodies.iter().map(idx).collect::<Result<_, _>>()?;
    let left: Vec<usize> = p.left_leg.iter().map(idx).collect::<Result<_, _>>()?;
    let right: Vec<usize> = p.right_leg.iter().map(idx).collect::<Result<_, _>>()?;

    // 1–3: Γ, LPF, local maxima.
    let gamma_raw = acceleration_profile(tracks, &all, fps);
    let mut gamma_filtered = Vec::new();
    lowpass_zero_phase(
        &gamma_raw,
        p.lpf_cutoff_hz,
        fps,
        p.lpf_order,
        &mut gamma_filtered,
    );
    let gmax = gamma_filtered.iter().fold(0.0, |m: f64, &v| m.max(v));
    let candidates = local_maxima(
        &gamma_filtered,
        frames_of(p.neighbourhood_s, fps),
        p.min_peak_fraction * gmax,
    );

    // 4: periodic-leg filter.
    let mut leg_left = Vec::new();
    let mut leg_right = Vec::new();
    lowpass_zero_phase(
        &acceleration_profile(tracks, &left, fps),
        p.lpf_cutoff_hz,
        fps,
        p.lpf_order,
        &mut leg_left,
    );
    lowpass_zero_phase(
        &acceleration_profile(tracks, &right, fps),
        p.lpf_cutoff_hz,
        fps,
        p.lpf_order,
        &mut leg_right,
    );
    let w = frames_of(p.leg_window_s, fps);
    let [per_lo, per_hi] = p.stride_period_s.map(|s| frames_of(s, fps));
    let [lag_lo, lag_hi] = p.step_lag_s.map(|s| frames_of(s, fps));
    // Correlations over fewer samples than a third of a stride are noise.
    let min_overlap = (per_lo / 2).max(5);
    let mut leg_scores = Vec::with_capacity(candidates.len());
    let mut after_leg_filter = Vec::with_capacity(candidates.len());
    for &t in &candidates {
        // A window of fixed length, shifted inside the clip at its ends (a clipped one would hold less than a
        // stride next to the first and last frames).
        let mut lo = t.saturating_sub(w);
        let mut hi = (lo + 2 * w).min(n - 1);
        if hi - lo < 2 * w {
            lo = hi.saturating_sub(2 * w);
            hi = (lo + 2 * w).min(n - 1);
        }
        let (l, r) = (&leg_left[lo..=hi], &leg_right[lo..=hi]);
        let periodicity = 0.5
            * (max_lagged(l, l, per_lo, per_hi, false, min_overlap)
                + max_lagged(r, r, per_lo, per_hi, false, min_overlap));
        let phase_similarity = max_lagged(l, r, lag_lo, lag_hi, true, min_overlap);
        let in_phase_similarity = lagged_correlation(l, r, 0);
        let g = gamma_filtered[t];
        let leg_share = if g > 0.0 {
            ((leg_left[t] + leg_right[t]) / g).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let removed = periodicity >= p.periodicity_min
            && phase_similarity >= p.phase_similarity_min
            && phase_similarity > in_phase_similarity
            && leg_share >= p.leg_share_min;
        leg_scores.push(LegScores {
            frame: t,
            periodicity,
            phase_similarity,
            in_phase_similarity,
            leg_share,
            removed,
        });
        if !removed {
            after_leg_filter.push(t);
        }
    }

    // 5: object events.
    let object = object_pos.map(|op| object_stages(op, fps, p));
    let (events, t_o): (&[usize], Option<usize>) = match &object {
        Some(o) => (&o.events, o.t_o),
        None => (&[], None),
    };

    // 6: combine.
    let delta = frames_of(p.delta_s, fps);
    let near = |a: usize, b: usize| a.abs_diff(b) <= delta;
    let retained: Vec<usize> = after_leg_filter
        .iter()
        .copied()
        .filter(|&t| match t_o {
            None => true,
            Some(to) => t <= to || events.iter().any(|&s| near(t, s)),
        })
        .collect();
    let object_new: Vec<usize> = events
        .iter()
        .copied()
        .filter(|&s| retained.iter().all(|&t| !near(s, t)))
        .collect();
    let mut salient = vec![0, n - 1];
    salient.extend_from_slice(&retained);
    salient.extend_from_slice(&object_new);
    salient.sort_unstable();
    salient.dedup();

    Ok(Extraction {
        fps,
        frames: n,
        gamma_raw,
        gamma_filtered,
        leg_left,
        leg_right,
        candidates,
        leg_scores,
        after_leg_filter,
        object,
        retained,
        object_new,
        salient,
    })
}

fn object_stages(op: &[[f64; 3]], fps: f64, p: &SaliencyParams) -> ObjectStages {
    let height: Vec<f64> = op.iter().map(|v| v[2]).collect();
    let mut acc = Vec::new();
    second_difference(&height, fps, &mut acc);
    let mut accel_filtered = Vec::new();
    lowpass_zero_phase(
        &acc,
        p.object_lpf_cutoff_hz,
        fps,
        p.lpf_order,
        &mut accel_filtered,
    );
    let magnitude: Vec<f64> = accel_filtered.iter().map(|a| a.abs()).collect();
    let peaks = local_maxima(
        &magnitude,
        frames_of(p.object_neighbourhood_s, fps),
        p.object_accel_min,
    );
    let largest = peaks.iter().map(|&t| magnitude[t]).fold(0.0, f64::max);
    let events = peaks
        .into_iter()
        .filter(|&t| magnitude[t] >= p.object_accel_rel_min * largest)
        .collect();
    let start = op.first().copied().unwrap_or([0.0; 3]);
    let t_o = op.iter().position(|v| {
        let d = [v[0] - start[0], v[1] - start[1], v[2] - start[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() > p.object_move_threshold_m
    });
    ObjectStages {
        height,
        accel_filtered,
        events,
        t_o,
    }
}

/// Load-independent entry point: FK of the clip's bodies, then [`extract_tracks`].
pub fn extract_clip<K: BodyKinematics>(
    clip: &Clip,
    fk: &mut K,
    p: &SaliencyParams,
) -> Result<Extraction, SaliencyError> {
    let tracks = tracks_from_clip(clip, fk, &p.bodies)?;
    extract_tracks(
        &tracks,
        clip.fps,
        clip.object.as_ref().map(|o| o.pos.as_slice()),
        p,
    )
}
