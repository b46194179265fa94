//! `kino bench keyframes`: keyframe extraction throughput (clip load, FK and saliency) on one core.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use kino_keyframes::bodies::G1Kinematics;
use kino_keyframes::clip;
use kino_keyframes::saliency::{self, SaliencyParams};
use serde::Serialize;

/// The goal, frames per second.
pub const GOAL_FRAMES_PER_S: f64 = 100_000.0;

/// `kino bench keyframes --json`.
#[derive(Debug, Clone, Serialize)]
pub struct KeyframesBench {
    pub bench: &'static str,
    pub clip: String,
    pub frames_per_clip: usize,
    pub iterations: usize,
    pub threads: usize,
    pub pinned_cpu0: bool,
    pub frames_per_s: f64,
    pub load_frames_per_s: f64,
    pub fk_extract_frames_per_s: f64,
    pub us_per_clip: f64,
    pub salient_keyframes: usize,
    pub goal_frames_per_s: f64,
    pub meets_goal: bool,
}

/// Extraction throughput on one clip (default: the box clip NPZ in $KINO_SHARED or ../shared) for at least
/// `seconds`, pinned to CPU 0 (best effort) so that "one core" means one core.
pub fn bench_keyframes(clip: Option<PathBuf>, seconds: f64) -> Result<KeyframesBench> {
    let path = clip.unwrap_or_else(|| {
        kino_keyframes::shared_dir().join("motions/g1_omomo_sub3_largebox_003_w_obj.npz")
    });
    if !path.exists() {
        bail!(
            "{}: clip not found (set KINO_SHARED or pass --clip)",
            path.display()
        );
    }
    let pinned = kino_rt::set_affinity(0).is_ok();
    let load = clip::LoadOptions::default();
    let params = SaliencyParams::default();
    let mut fk = G1Kinematics::new();
    // Warm-up (page cache, allocator).
    let warm = clip::load(&path, &load)?;
    let frames_per_clip = warm.frames();
    let (mut t_load, mut t_extract) = (0.0f64, 0.0f64);
    let mut iterations = 0usize;
    let start = Instant::now();
    let mut salient = 0;
    while start.elapsed().as_secs_f64() < seconds || iterations < 3 {
        let t0 = Instant::now();
        let c = clip::load(&path, &load)?;
        let t1 = Instant::now();
        let e = saliency::extract_clip(&c, &mut fk, &params)?;
        let t2 = Instant::now();
        salient = e.salient.len();
        t_load += (t1 - t0).as_secs_f64();
        t_extract += (t2 - t1).as_secs_f64();
        iterations += 1;
    }
    let frames = (frames_per_clip * iterations) as f64;
    let total = t_load + t_extract;
    let fps = frames / total;
    Ok(KeyframesBench {
        bench: "keyframes",
        clip: path.display().to_string(),
        frames_per_clip,
        iterations,
        threads: 1,
        pinned_cpu0: pinned,
        frames_per_s: fps,
        load_frames_per_s: frames / t_load,
        fk_extract_frames_per_s: frames / t_extract,
        us_per_clip: total / iterations as f64 * 1e6,
        salient_keyframes: salient,
        goal_frames_per_s: GOAL_FRAMES_PER_S,
        meets_goal: fps >= GOAL_FRAMES_PER_S,
    })
}
