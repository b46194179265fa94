//! The box's pose from its AprilTags in views MuJoCo renders (640×480, from 1 to 2.5 m at head height, the box
//! turned ±45°) against the simulator's pose of the box: the views `kino bench perception` measures.

use kino_benchmarks::perception::sweep;

#[test]
fn the_box_pose_from_its_tags_in_rendered_views_matches_the_simulator_from_one_to_two_and_a_half_metres(
) {
    let s = sweep(&[1.0, 1.5, 2.0, 2.5], &[-45.0, -20.0, 0.0, 20.0, 45.0]).unwrap();
    let (errs, missed) = (s.errors, s.missed);
    assert_eq!(missed, 0, "a tag was accepted in every view");
    assert_eq!(errs.len(), 20);
    for e in errs {
        // The bounds at 1–2 m; twice them at 2.5 m (the tag is ~45 px across there). Measured on
        // 2026-12-17: at most 6.5 mm and 0.23° (rendered images: no sensor noise, no blur).
        let (pmax, ymax) = if e.distance_m <= 2.0 {
            (20.0, 3.0)
        } else {
            (40.0, 6.0)
        };
        assert!(e.pos_err_mm <= pmax && e.yaw_err_deg <= ymax, "{e:?}");
    }
}
