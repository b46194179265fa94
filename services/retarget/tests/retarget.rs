//! Retargeting whole keyframes: the real box clip moved to another box, root-only placement, the bus handler.
// The robot crate's test helpers (paths to ../shared and the venv, a seeded RNG) serve these tests too.
#[path = "../../../runtime/robot/tests/common/mod.rs"]
mod common;
use common::shared;
use kino_retarget::clip::Clip;
use kino_retarget::glam::{DQuat, DVec3};
use kino_retarget::{
    keyframe_pose, BoxFrame, BoxTransform, Keyframe, RetargetError, RetargetInput, Retargeter,
};

/// Half-extents of the clip's box: mesh bounding box 0.471 × 0.459 × 0.408 m (shared/motions/README.md).
const HALF: [f64; 3] = [0.2355, 0.2295, 0.204];

fn box_clip() -> Clip {
    let p = shared().join("motions/g1_omomo_sub3_largebox_003_w_obj.csv");
    Clip::parse(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

fn source_box(k: &Keyframe) -> BoxFrame {
    let q = k.object_quat;
    BoxFrame::new(
        "source",
        k.object_pos.to_array(),
        [q.w, q.x, q.y, q.z],
        HALF,
    )
    .unwrap()
}

/// The lift-off keyframe and the box 0.3 m further from the robot, turned 30°, 20 % smaller, on the floor.
fn lift_off_case() -> (Keyframe, BoxFrame, BoxFrame) {
    let clip = box_clip();
    let i = clip
        .lift_off_frame(0.005)
        .expect("the box leaves the floor");
    // Facts of the clip: box on the floor at z 0.183–0.184 m, lifted during frames 61–246.
    assert!((30..80).contains(&i), "lift-off frame {i}");
    let k = clip.frame(i).unwrap();
    let s = source_box(&k);
    let away = (s.center - k.root_pos).with_z(0.0).normalize();
    let target = BoxFrame {
        center: DVec3::new(s.center.x, s.center.y, s.center.z * 0.8) + away * 0.3,
        rot: DQuat::from_rotation_z(30f64.to_radians()) * s.rot,
        half: s.half * 0.8,
    };
    (k, s, target)
}

#[test]
fn the_lift_off_keyframe_retargeted_to_a_farther_turned_smaller_box_puts_palms_on_its_sides_and_soles_on_the_floor(
) {
    let (k, s, t) = lift_off_case();
    let mut r = Retargeter::default();
    let before = r.effectors(&k);
    let input = RetargetInput {
        keyframe: k,
        source_object: Some(s),
        target_object: Some(t),
        current_root_pos: k.root_pos,
        current_root_quat: k.root_quat,
        use_object: true,
    };
    let out = r.retarget(&input).unwrap_or_else(|e| panic!("{e}"));
    let after = r.effectors(&out.keyframe);
    let tr = BoxTransform::new(s, t);
    for (i, name) in ["left_palm", "right_palm"].iter().enumerate() {
        let (src, got) = (before[2 + i], after[2 + i]);
        // On the new box's side: the same normalised place as on the old box, within 1 cm.
        let err = (got - tr.point(src)).length();
        assert!(
            err <= 0.01,
            "{name}: {err:.4} m from its place on the new box"
        );
        let (ns, nt) = (s.normalised(src), t.normalised(got));
        assert!(
            ns.x.abs() > 0.7 && ((nt.x.abs() - ns.x.abs()) * t.half.x).abs() <= 0.01,
            "{name}: side coordinate {ns} → {nt}"
        );
    }
    for (i, name) in ["left_sole", "right_sole"].iter().enumerate() {
        let z = after[i].z;
        assert!(z.abs() <= 0.005, "{name} at height {z:.4} m");
        assert!((z - before[i].z).abs() <= 0.005, "{name} moved vertically");
    }
    // The root kept its height; the object in K* is the target box.
    assert!((after[4].z - before[4].z).abs() <= 0.01);
    assert_eq!(out.keyframe.object_pos, t.center);
    assert!(out.keyframe.has_object);
    let ik = out.ik.expect("IK ran");
    assert!(ik.converged, "{ik:?}");
}

#[test]
fn retargeting_to_the_same_box_keeps_the_keyframe() {
    let (k, s, _) = lift_off_case();
    let mut r = Retargeter::default();
    let input = RetargetInput {
        keyframe: k,
        source_object: Some(s),
        target_object: Some(s),
        current_root_pos: k.root_pos,
        current_root_quat: k.root_quat,
        use_object: true,
    };
    let out = r.retarget(&input).unwrap();
    assert_eq!(
        out.ik.as_ref().unwrap().iterations,
        0,
        "already converged at the start"
    );
    assert!((out.keyframe.root_pos - k.root_pos).length() < 1e-9);
    for (a, b) in out.keyframe.q.iter().zip(k.q.iter()) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn with_the_object_flag_false_only_the_root_is_placed() {
    let (k, s, t) = lift_off_case();
    let mut r = Retargeter::default();
    // With both boxes: the root follows the box horizontally and turns with it; joints stay; object zeroed.
    let input = RetargetInput {
        keyframe: k,
        source_object: Some(s),
        target_object: Some(t),
        current_root_pos: DVec3::ZERO,
        current_root_quat: DQuat::IDENTITY,
        use_object: false,
    };
    let out = r.retarget(&input).unwrap();
    let tr = BoxTransform::new(s, t);
    assert!(out.ik.is_none());
    assert_eq!(out.keyframe.q, k.q);
    assert!((out.keyframe.root_pos - tr.root(k.root_pos)).length() < 1e-12);
    assert_eq!(out.keyframe.root_pos.z, k.root_pos.z);
    assert!(!out.keyframe.has_object);
    assert_eq!(out.keyframe.object_pos, DVec3::ZERO);
    // Without an object: placed at the robot's current position and heading, height and tilt kept.
    let cur = DVec3::new(2.0, -1.0, 0.7);
    let heading = DQuat::from_rotation_z(1.0);
    let input = RetargetInput {
        keyframe: k,
        source_object: None,
        target_object: None,
        current_root_pos: cur,
        current_root_quat: heading,
        use_object: false,
    };
    let out = r.retarget(&input).unwrap();
    assert_eq!(out.keyframe.root_pos, DVec3::new(2.0, -1.0, k.root_pos.z));
    let fwd = out.keyframe.root_quat * DVec3::X;
    let fwd0 = k.root_quat * DVec3::X;
    assert!((fwd.z - fwd0.z).abs() < 1e-9, "tilt kept");
    assert!(
        (fwd.y.atan2(fwd.x) - 1.0).abs() < 1e-9,
        "heading taken from the robot"
    );
}

#[test]
fn a_box_far_wider_than_the_arms_reach_is_refused_with_residuals() {
    let (k, s, _) = lift_off_case();
    let t = BoxFrame {
        half: s.half * DVec3::new(4.0, 4.0, 1.0),
        ..s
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
    match r.retarget(&input) {
        Err(RetargetError::Unreachable { residuals, .. }) => {
            assert!(
                residuals
                    .iter()
                    .any(|t| t.name.ends_with("palm") && t.error > 0.05),
                "{residuals:?}"
            );
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

fn request(k: &Keyframe, s: &BoxFrame, t: &BoxFrame) -> ipc_schemas::RetargetRequest {
    let frame = |b: &BoxFrame| ipc_schemas::ObjectFrame {
        pos: b.center.as_vec3().to_array(),
        quat: [
            b.rot.w as f32,
            b.rot.x as f32,
            b.rot.y as f32,
            b.rot.z as f32,
        ],
        half_extents: b.half.as_vec3().to_array(),
    };
    ipc_schemas::RetargetRequest {
        request_id: 42,
        keyframe: keyframe_pose(k),
        source_object: frame(s),
        target_object: frame(t),
        current_root_pos: k.root_pos.as_vec3().to_array(),
        current_root_quat: [1.0, 0.0, 0.0, 0.0],
        use_object: 1,
        ..Default::default()
    }
}

#[test]
fn the_bus_handler_answers_with_the_retargeted_keyframe_or_a_typed_status() {
    use ipc_schemas::status;
    let (k, s, t) = lift_off_case();
    let mut r = Retargeter::default();
    let ok = r.handle(&request(&k, &s, &t));
    assert_eq!(ok.status, status::OK, "{:?}", ok.error);
    assert_eq!(ok.request_id, 42);
    assert!(
        ok.residuals_m.iter().take(4).all(|&e| e <= 1.5e-3),
        "{:?}",
        ok.residuals_m
    );
    assert!(ok.keyframe.has_object == 1 && ok.iterations > 0);
    assert_eq!(ok.keyframe.object_pos, t.center.as_vec3().to_array());

    let mut nan = request(&k, &s, &t);
    nan.keyframe.q[3] = f32::NAN;
    let resp = r.handle(&nan);
    assert_eq!(resp.status, status::NON_FINITE_INPUT);
    assert!(
        resp.error.as_str().unwrap().contains("joint"),
        "{:?}",
        resp.error
    );

    let mut flat = request(&k, &s, &t);
    flat.target_object.half_extents = [0.2, 0.0, 0.2];
    let resp = r.handle(&flat);
    assert_eq!(resp.status, status::INVALID_INPUT);
    assert!(
        resp.error.as_str().unwrap().contains("half-extents"),
        "{:?}",
        resp.error
    );

    let wide = BoxFrame {
        half: s.half * DVec3::new(4.0, 4.0, 1.0),
        ..s
    };
    let resp = r.handle(&request(&k, &s, &wide));
    assert_eq!(resp.status, status::UNREACHABLE);
    assert!(
        resp.residuals_m[2] > 0.05 || resp.residuals_m[3] > 0.05,
        "{:?}",
        resp.residuals_m
    );
    assert!(resp.error.as_str().unwrap().contains("palm"));
}
