//! Helpers shared by the integration tests: the reference data folder, temp files, synthetic motions.
#![allow(dead_code)]

use std::path::PathBuf;

use kino_keyframes::bodies::{BodyTracks, DEFAULT_BODIES};

pub const FPS: f64 = 50.0;

pub fn shared() -> PathBuf {
    kino_keyframes::shared_dir()
}

pub fn motion(name: &str) -> PathBuf {
    shared().join("motions").join(name)
}

/// A fresh, empty folder for one test.
pub fn temp_dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kino_keyframes_{}_{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn bodies() -> Vec<String> {
    DEFAULT_BODIES.iter().map(|s| s.to_string()).collect()
}

fn smooth_bump(x: f64) -> f64 {
    // 0 outside [0, 1], sin² bump inside: C¹, like a foot's swing height.
    if (0.0..1.0).contains(&x) {
        (std::f64::consts::PI * x).sin().powi(2)
    } else {
        0.0
    }
}

fn smooth_step(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Positions of the 14 default bodies for a walking robot at time `s`: the legs swing alternately (left in
/// the first 40 % of each `stride` s, right half a stride later), the upper body glides forward.
pub fn gait_frame(s: f64, stride: f64) -> Vec<[f64; 3]> {
    let v = 0.5; // m/s
    let x0 = v * s;
    let leg = |side: f64, phase_offset: f64| -> [[f64; 3]; 3] {
        let ph = ((s / stride) + phase_offset).rem_euclid(1.0);
        let swing = ph / 0.4;
        let lift = smooth_bump(swing);
        // The foot moves forward during its swing and rests otherwise.
        let strides_done = ((s / stride) + phase_offset).floor();
        let fx = v * stride * (strides_done + smooth_step(swing)) - v * stride * phase_offset;
        let y = 0.12 * side;
        [
            [x0, 0.06 * side, 0.70],
            [0.5 * (x0 + fx), y, 0.40 + 0.06 * lift],
            [fx, y, 0.08 + 0.10 * lift],
        ]
    };
    let l = leg(1.0, 0.0);
    let r = leg(-1.0, 0.5);
    let pelvis = [x0, 0.0, 0.78];
    let up = |dy: f64, z: f64| [x0, dy, z];
    vec![
        pelvis,
        l[0],
        l[1],
        l[2],
        r[0],
        r[1],
        r[2],
        up(0.0, 1.0),
        up(0.15, 1.2),
        up(0.2, 1.0),
        up(0.2, 0.8),
        up(-0.15, 1.2),
        up(-0.2, 1.0),
        up(-0.2, 0.8),
    ]
}

/// A standing robot (all bodies still).
pub fn stand_frame() -> Vec<[f64; 3]> {
    gait_frame(0.0, 1.0)
        .iter()
        .map(|p| [p[0], p[1], p[2]])
        .collect()
}

pub fn tracks(frames: usize, f: impl Fn(usize) -> Vec<[f64; 3]>) -> BodyTracks {
    let mut t = BodyTracks::new(bodies());
    for i in 0..frames {
        t.push_frame(&f(i));
    }
    t
}

/// Gaussian displacement bump (m) of width `sigma` s centred at `t0` s: an isolated acceleration spike.
pub fn bump(s: f64, t0: f64, sigma: f64, amp: f64) -> f64 {
    amp * (-((s - t0) / sigma).powi(2)).exp()
}

/// Index of a body among the defaults.
pub fn body(name: &str) -> usize {
    DEFAULT_BODIES.iter().position(|b| *b == name).unwrap()
}
