//! Each stage of the saliency pipeline on synthetic motions with known answers.
mod common;

use common::*;
use kino_keyframes::saliency::{extract_tracks, SaliencyParams};

fn secs(frames: &[usize]) -> Vec<f64> {
    frames.iter().map(|&f| f as f64 / FPS).collect()
}

#[test]
fn a_pure_alternating_gait_gives_no_salient_frames_beyond_the_first_and_last() {
    let n = 400;
    let tr = tracks(n, |i| gait_frame(i as f64 / FPS, 1.0));
    let e = extract_tracks(&tr, FPS, None, &SaliencyParams::default()).unwrap();
    // The steps do make acceleration peaks …
    assert!(e.candidates.len() >= 8, "candidates {:?}", e.candidates);
    // … and the leg filter removes every one of them.
    assert!(
        e.after_leg_filter.is_empty(),
        "kept {:?}; scores {:#?}",
        secs(&e.after_leg_filter),
        e.leg_scores
    );
    assert_eq!(e.salient, vec![0, n - 1]);
}

#[test]
fn an_isolated_acceleration_spike_while_standing_is_kept() {
    let n = 300;
    let wrist = body("right_wrist_yaw_link");
    let tr = tracks(n, |i| {
        let mut f = stand_frame();
        f[wrist][2] += bump(i as f64 / FPS, 3.0, 0.08, 0.10);
        f
    });
    let e = extract_tracks(&tr, FPS, None, &SaliencyParams::default()).unwrap();
    assert_eq!(e.candidates.len(), 1, "candidates {:?}", e.candidates);
    assert!(e.candidates[0].abs_diff(150) <= 1, "{:?}", e.candidates);
    assert_eq!(e.after_leg_filter, e.candidates);
    assert_eq!(e.salient, vec![0, e.candidates[0], n - 1]);
}

#[test]
fn an_arm_spike_during_walking_survives_the_leg_filter_while_the_steps_around_it_do_not() {
    let n = 400;
    let wrist = body("right_wrist_yaw_link");
    let tr = tracks(n, |i| {
        let s = i as f64 / FPS;
        let mut f = gait_frame(s, 1.0);
        f[wrist][2] += bump(s, 4.1, 0.06, 0.15);
        f
    });
    let e = extract_tracks(&tr, FPS, None, &SaliencyParams::default()).unwrap();
    let spike = e
        .leg_scores
        .iter()
        .find(|l| l.frame.abs_diff(205) <= 3)
        .expect("spike is a candidate");
    assert!(!spike.removed, "{spike:?}");
    assert!(spike.leg_share < 0.5, "{spike:?}");
    let removed = e.leg_scores.iter().filter(|l| l.removed).count();
    assert!(
        removed >= e.candidates.len() - 2,
        "scores {:#?}",
        e.leg_scores
    );
    assert!(e.salient.iter().any(|&f| f.abs_diff(205) <= 3));
}

#[test]
fn periodic_squats_with_both_legs_in_phase_are_not_taken_for_walking() {
    // Both legs bend together (a squat every 1.2 s): periodic, but not alternating.
    let n = 400;
    let tr = tracks(n, |i| {
        let s = i as f64 / FPS;
        let d = 0.15 * (1.0 - (2.0 * std::f64::consts::PI * s / 1.2).cos());
        let mut f = stand_frame();
        for (j, p) in f.iter_mut().enumerate() {
            // Pelvis and upper body drop fully, knees half, ankles stay.
            let k = match j {
                2 | 5 => 0.5,
                3 | 6 => 0.0,
                _ => 1.0,
            };
            p[2] -= k * d;
        }
        f
    });
    let e = extract_tracks(&tr, FPS, None, &SaliencyParams::default()).unwrap();
    assert!(e.candidates.len() >= 4, "{:?}", e.candidates);
    for l in &e.leg_scores {
        assert!(
            l.in_phase_similarity > l.phase_similarity - 1e-9 || !l.removed,
            "{l:?}"
        );
        assert!(!l.removed, "{l:?}");
    }
    assert_eq!(e.after_leg_filter, e.candidates);
}

/// Object: rests at 0.2 m, lifted to 0.8 m between 2 s and 3 s (cosine ramp), lowered between 6 s and 7 s.
fn object_height(s: f64) -> f64 {
    let ramp = |x: f64| 0.5 * (1.0 - (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos());
    0.2 + 0.6 * (ramp(s - 2.0) - ramp(s - 6.0))
}

#[test]
fn object_events_are_the_vertical_acceleration_peaks_and_t_o_is_when_it_starts_to_move() {
    let n = 450;
    let tr = tracks(n, |_| stand_frame());
    let obj: Vec<[f64; 3]> = (0..n)
        .map(|i| [1.0, 0.0, object_height(i as f64 / FPS)])
        .collect();
    let e = extract_tracks(&tr, FPS, Some(&obj), &SaliencyParams::default()).unwrap();
    let o = e.object.as_ref().unwrap();
    // The ramps' acceleration jumps at 2, 3, 6 and 7 s; the 3 Hz low-pass moves each |z̈| peak ≈ 0.1 s into
    // the ramp.
    let expect = [100usize, 150, 300, 350];
    assert_eq!(o.events.len(), 4, "events {:?}", o.events);
    for (got, want) in o.events.iter().zip(expect) {
        assert!(got.abs_diff(want) <= 8, "events {:?}", o.events);
    }
    let t_o = o.t_o.unwrap();
    assert!((100..=110).contains(&t_o), "T_o {t_o}");
    // No robot candidates at all: the object events are all new.
    assert!(e.candidates.is_empty());
    assert_eq!(e.object_new, o.events);
    let mut want = vec![0, n - 1];
    want.extend(&o.events);
    want.sort();
    assert_eq!(e.salient, want);
}

#[test]
fn after_t_o_only_robot_events_near_an_object_event_are_kept_and_lonely_object_events_are_added() {
    let n = 450;
    let wrist = body("right_wrist_yaw_link");
    // Robot spikes: 1.0 s (before T_o), 4.5 s (object held still: no object event near), 6.1 s (just after the
    // set-down starts at 6.0 s).
    let tr = tracks(n, |i| {
        let s = i as f64 / FPS;
        let mut f = stand_frame();
        f[wrist][2] += bump(s, 1.0, 0.08, 0.1) + bump(s, 4.5, 0.08, 0.1) + bump(s, 6.1, 0.08, 0.1);
        f
    });
    let obj: Vec<[f64; 3]> = (0..n)
        .map(|i| [1.0, 0.0, object_height(i as f64 / FPS)])
        .collect();
    let e = extract_tracks(&tr, FPS, Some(&obj), &SaliencyParams::default()).unwrap();
    let near = |v: &[usize], f: usize| v.iter().any(|&x| x.abs_diff(f) <= 2);
    assert_eq!(e.after_leg_filter.len(), 3, "{:?}", e.after_leg_filter);
    assert!(
        near(&e.retained, 50),
        "before T_o is kept: {:?}",
        e.retained
    );
    assert!(
        !near(&e.retained, 225),
        "no object event near 4.5 s: {:?}",
        e.retained
    );
    assert!(
        near(&e.retained, 305),
        "within δ of the 6.0 s event: {:?}",
        e.retained
    );
    // Object events at 2, 3, 7 s are new; the 6 s one coincides with the retained robot event.
    assert_eq!(e.object_new.len(), 3, "{:?}", e.object_new);
    assert!(!near(&e.object_new, 300));
    assert!(!near(&e.salient, 225));
    assert_eq!(e.salient.len(), 2 + 2 + 3, "{:?}", e.salient);
}

#[test]
fn parameters_are_validated() {
    let tr = tracks(100, |_| stand_frame());
    let p = SaliencyParams {
        lpf_cutoff_hz: 0.0,
        ..SaliencyParams::default()
    };
    assert!(extract_tracks(&tr, FPS, None, &p).is_err());
    let p = SaliencyParams {
        left_leg: vec!["tail_link".into()],
        ..SaliencyParams::default()
    };
    let err = extract_tracks(&tr, FPS, None, &p).unwrap_err().to_string();
    assert!(err.contains("tail_link"), "{err}");
}
