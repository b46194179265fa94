//! The saliency extraction on the real box clip (shared/motions): object events, leg filter, formats,
//! the robot-only variant, and FK against the positions stored in the NPZ.
mod common;

use common::*;
use kino_keyframes::bodies::G1Kinematics;
use kino_keyframes::clip::{self, LoadOptions};
use kino_keyframes::saliency::{extract_clip, Extraction, SaliencyParams};

fn extract(name: &str) -> Extraction {
    let c = clip::load(motion(name), &LoadOptions::default()).unwrap();
    extract_clip(&c, &mut G1Kinematics::new(), &SaliencyParams::default()).unwrap()
}

const LIFT_S: f64 = 1.22; // box leaves the floor (> 0.3 m from frame 61), shared/motions/README.md
const SET_DOWN_S: f64 = 4.92; // below 0.3 m again after frame 246

#[test]
fn the_salient_set_has_frames_near_the_lift_and_the_set_down_and_both_ends() {
    let e = extract("g1_omomo_sub3_largebox_003_w_obj.npz");
    let near = |s: f64| {
        e.salient
            .iter()
            .any(|&f| (f as f64 / e.fps - s).abs() <= 0.2)
    };
    assert!(near(LIFT_S), "salient {:?}", e.salient);
    assert!(near(SET_DOWN_S), "salient {:?}", e.salient);
    assert_eq!(e.salient.first(), Some(&0));
    assert_eq!(e.salient.last(), Some(&324));
    // Sparse: a handful of keyframes, not every step.
    assert!(e.salient.len() <= 10, "{:?}", e.salient);
    let o = e.object.as_ref().unwrap();
    let t_o = o.t_o.unwrap() as f64 / e.fps;
    assert!(t_o > 0.7 && t_o < LIFT_S, "T_o {t_o}");
    assert!(
        o.events
            .iter()
            .any(|&s| (s as f64 / e.fps - LIFT_S).abs() <= 0.2),
        "{:?}",
        o.events
    );
    assert!(
        o.events
            .iter()
            .any(|&s| (s as f64 / e.fps - SET_DOWN_S).abs() <= 0.2),
        "{:?}",
        o.events
    );
}

#[test]
fn the_leg_filter_removes_most_candidates_of_the_carrying_walk() {
    let e = extract("g1_omomo_sub3_largebox_003_w_obj.npz");
    let h = &e.object.as_ref().unwrap().height;
    // The carrying walk: the box held high (> 0.6 m).
    let carrying: Vec<_> = e.leg_scores.iter().filter(|l| h[l.frame] > 0.6).collect();
    assert!(carrying.len() >= 4, "{:?}", e.leg_scores);
    let removed = carrying.iter().filter(|l| l.removed).count();
    assert!(
        removed * 4 >= carrying.len() * 3,
        "removed {removed} of {}: {carrying:#?}",
        carrying.len()
    );
    // … while the crouch before the lift is kept.
    assert!(e
        .after_leg_filter
        .iter()
        .any(|&f| (f as f64 / e.fps - LIFT_S).abs() <= 0.2));
}

#[test]
fn the_npz_and_csv_versions_give_the_same_result() {
    let a = extract("g1_omomo_sub3_largebox_003_w_obj.npz");
    let b = extract("g1_omomo_sub3_largebox_003_w_obj.csv");
    assert_eq!(a.candidates, b.candidates);
    assert_eq!(a.after_leg_filter, b.after_leg_filter);
    assert_eq!(a.salient, b.salient);
    let (oa, ob) = (a.object.unwrap(), b.object.unwrap());
    assert_eq!(oa.events, ob.events);
    assert_eq!(oa.t_o, ob.t_o);
}

#[test]
fn the_robot_only_variant_has_no_object_events_and_differs_only_in_the_object_stages() {
    let w = extract("g1_omomo_sub3_largebox_003_w_obj.csv");
    let r = extract("g1_omomo_sub3_largebox_003_robot_only.csv");
    assert!(r.object.is_none());
    assert!(r.object_new.is_empty());
    assert_eq!(
        r.retained, r.after_leg_filter,
        "without an object every leg-filtered candidate stays"
    );
    let t_o = w.object.as_ref().unwrap().t_o.unwrap();
    // Before the object moves both clips give the same keyframes (to 0.1 s: the retargetings differ a little).
    let before = |e: &Extraction| {
        e.salient
            .iter()
            .copied()
            .filter(|&f| f < t_o)
            .collect::<Vec<_>>()
    };
    let (bw, br) = (before(&w), before(&r));
    assert_eq!(bw.len(), br.len(), "{bw:?} vs {br:?}");
    for (a, b) in bw.iter().zip(&br) {
        assert!(a.abs_diff(*b) <= 5, "{bw:?} vs {br:?}");
    }
    // Every difference lies in the object stages (from T_o on).
    let diff: Vec<usize> = w
        .salient
        .iter()
        .filter(|f| !r.salient.contains(f))
        .chain(r.salient.iter().filter(|f| !w.salient.contains(f)))
        .copied()
        .collect();
    assert!(!diff.is_empty(), "the object must change something");
    for f in diff.iter().filter(|f| !bw.contains(f) && !br.contains(f)) {
        assert!(*f >= t_o, "difference at {f} before T_o {t_o}");
    }
    // The leg filter still removes the carrying walk without the object.
    assert!(
        r.leg_scores.iter().filter(|l| l.removed).count() >= 3,
        "{:#?}",
        r.leg_scores
    );
}

#[test]
fn fk_of_the_clip_reproduces_the_body_positions_stored_in_the_npz() {
    // The NPZ stores holosoma's body positions; FK of the project's model must agree (README: ankles 0 mm,
    // wrists ≤ 5.3 mm, torso ≤ 10.6 mm).
    let path = motion("g1_omomo_sub3_largebox_003_w_obj.npz");
    let mut zip = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
    let names: Vec<String> = npyz::NpyFile::new(zip.by_name("body_names.npy").unwrap())
        .unwrap()
        .into_vec()
        .unwrap();
    let pos = npyz::NpyFile::new(zip.by_name("body_pos_w.npy").unwrap()).unwrap();
    let nb = pos.shape()[1] as usize;
    let pos: Vec<f64> = pos.into_vec().unwrap();
    let c = clip::load(&path, &LoadOptions::default()).unwrap();
    let bodies = bodies();
    let tracks =
        kino_keyframes::bodies::tracks_from_clip(&c, &mut G1Kinematics::new(), &bodies).unwrap();
    for (j, b) in bodies.iter().enumerate() {
        let k = names
            .iter()
            .position(|n| n == b)
            .unwrap_or_else(|| panic!("{b} not in the npz"));
        let tol = if b == "torso_link" { 0.011 } else { 0.006 };
        for t in (0..c.frames()).step_by(7) {
            let p = tracks.frame(t)[j];
            let s = &pos[(t * nb + k) * 3..(t * nb + k) * 3 + 3];
            let d = ((p[0] - s[0]).powi(2) + (p[1] - s[1]).powi(2) + (p[2] - s[2]).powi(2)).sqrt();
            assert!(d < tol, "{b} frame {t}: {d:.4} m");
        }
    }
}
