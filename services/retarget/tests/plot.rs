//! The retargeting figure is drawn: a PNG with the skeleton before and after next to both boxes.
// The robot crate's test helpers (paths to ../shared and the venv, a seeded RNG) serve these tests too.
#[path = "../../../runtime/robot/tests/common/mod.rs"]
mod common;
use common::shared;
use kino_retarget::clip::Clip;
use kino_retarget::glam::{DQuat, DVec3};
use kino_retarget::{BoxFrame, RetargetInput, Retargeter};

#[test]
fn the_retargeting_figure_is_written_as_a_png_with_both_skeletons_drawn() {
    let p = shared().join("motions/g1_omomo_sub3_largebox_003_w_obj.csv");
    let clip = Clip::parse(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let k = clip.frame(clip.lift_off_frame(0.005).unwrap()).unwrap();
    let q = k.object_quat;
    let s = BoxFrame::new(
        "source",
        k.object_pos.to_array(),
        [q.w, q.x, q.y, q.z],
        [0.2355, 0.2295, 0.204],
    )
    .unwrap();
    let t = BoxFrame {
        center: s.center + DVec3::new(0.3, 0.0, 0.0),
        rot: DQuat::from_rotation_z(0.5) * s.rot,
        half: s.half * 0.8,
    };
    let mut r = Retargeter::default();
    let input = RetargetInput {
        keyframe: k,
        source_object: Some(s),
        target_object: Some(t),
        current_root_pos: k.root_pos,
        current_root_quat: k.root_quat,
        use_object: true,
    };
    let out = r.retarget(&input).unwrap();
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("retarget_figure.png");
    let _ = std::fs::remove_file(&path);
    kino_retarget::plot::plot_retarget(
        &path,
        r.model(),
        &k,
        Some(&s),
        &out.keyframe,
        Some(&t),
        "lift-off keyframe → moved box",
    )
    .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // A blank 1400×700 canvas compresses to a few KB; lines and boxes make it larger.
    assert!(bytes.len() > 20_000, "{} bytes", bytes.len());
    eprintln!("figure: {}", path.display());
}
