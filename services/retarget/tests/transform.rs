//! Properties of the box-normalised transform.
// The robot crate's test helpers (paths to ../shared and the venv, a seeded RNG) serve these tests too.
#[path = "../../../runtime/robot/tests/common/mod.rs"]
mod common;
use common::Rng;
use kino_retarget::glam::{DQuat, DVec3};
use kino_retarget::{BoxError, BoxFrame, BoxTransform};

fn random_box(rng: &mut Rng) -> BoxFrame {
    let axis = DVec3::new(
        rng.uniform(-1.0, 1.0),
        rng.uniform(-1.0, 1.0),
        rng.uniform(-1.0, 1.0),
    )
    .normalize();
    let q = DQuat::from_axis_angle(axis, rng.uniform(-3.0, 3.0));
    BoxFrame::new(
        "test",
        [
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
            rng.uniform(0.0, 1.0),
        ],
        [q.w, q.x, q.y, q.z],
        [
            rng.uniform(0.05, 0.5),
            rng.uniform(0.05, 0.5),
            rng.uniform(0.05, 0.5),
        ],
    )
    .unwrap()
}

fn random_point(rng: &mut Rng) -> DVec3 {
    DVec3::new(
        rng.uniform(-2.0, 2.0),
        rng.uniform(-2.0, 2.0),
        rng.uniform(0.0, 1.5),
    )
}

#[test]
fn the_transform_is_the_identity_when_source_and_target_are_the_same_box() {
    let mut rng = Rng::seeded(1);
    for _ in 0..200 {
        let b = random_box(&mut rng);
        let t = BoxTransform::new(b, b);
        let p = random_point(&mut rng);
        assert!((t.point(p) - p).length() < 1e-12);
        assert!((t.root(p) - p).length() < 1e-12);
    }
}

#[test]
fn a_translated_box_moves_every_target_by_the_same_translation() {
    let mut rng = Rng::seeded(2);
    for _ in 0..200 {
        let s = random_box(&mut rng);
        let d = DVec3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-0.2, 0.2),
        );
        let t = BoxTransform::new(
            s,
            BoxFrame {
                center: s.center + d,
                ..s
            },
        );
        let p = random_point(&mut rng);
        assert!((t.point(p) - (p + d)).length() < 1e-12);
    }
}

#[test]
fn a_rotated_box_rotates_every_target_about_its_centre() {
    let mut rng = Rng::seeded(3);
    for _ in 0..200 {
        let s = random_box(&mut rng);
        let r = DQuat::from_rotation_z(rng.uniform(-3.0, 3.0));
        let t = BoxTransform::new(
            s,
            BoxFrame {
                rot: r * s.rot,
                ..s
            },
        );
        let p = random_point(&mut rng);
        let expected = s.center + r * (p - s.center);
        assert!((t.point(p) - expected).length() < 1e-12);
        // The heading change the root gets is the box's.
        assert!((t.yaw() * DVec3::X - r * DVec3::X).length() < 1e-9);
    }
}

#[test]
fn a_scaled_box_scales_every_target_along_its_own_axes() {
    let mut rng = Rng::seeded(4);
    for _ in 0..200 {
        let s = random_box(&mut rng);
        let k = DVec3::new(
            rng.uniform(0.5, 1.5),
            rng.uniform(0.5, 1.5),
            rng.uniform(0.5, 1.5),
        );
        let t = BoxTransform::new(
            s,
            BoxFrame {
                half: s.half * k,
                ..s
            },
        );
        let p = random_point(&mut rng);
        let local = s.rot.inverse() * (p - s.center);
        let expected = s.center + s.rot * (local * k);
        assert!((t.point(p) - expected).length() < 1e-12);
        // Normalised coordinates are preserved.
        assert!((t.target.normalised(t.point(p)) - s.normalised(p)).length() < 1e-12);
    }
}

#[test]
fn the_root_moves_horizontally_and_keeps_its_height() {
    let mut rng = Rng::seeded(5);
    for _ in 0..200 {
        let (s, d) = (random_box(&mut rng), random_box(&mut rng));
        let t = BoxTransform::new(s, d);
        let p = random_point(&mut rng);
        let r = t.root(p);
        assert_eq!(r.z, p.z);
        assert!((r.truncate() - t.point(p).truncate()).length() < 1e-12);
    }
}

#[test]
fn invalid_object_frames_are_refused_naming_the_problem() {
    let q = [1.0, 0.0, 0.0, 0.0];
    assert!(matches!(
        BoxFrame::new("target", [f64::NAN, 0.0, 0.0], q, [0.1; 3]),
        Err(BoxError::NonFinite {
            field: "centre",
            ..
        })
    ));
    assert!(matches!(
        BoxFrame::new("target", [0.0; 3], q, [0.1, 0.0, 0.1]),
        Err(BoxError::BadHalfExtents { .. })
    ));
    assert!(matches!(
        BoxFrame::new("target", [0.0; 3], [2.0, 0.0, 0.0, 0.0], [0.1; 3]),
        Err(BoxError::BadQuaternion { .. })
    ));
    let e = BoxFrame::new("source", [0.0; 3], q, [-0.1, 0.1, 0.1])
        .unwrap_err()
        .to_string();
    assert!(e.contains("source") && e.contains("half-extents"), "{e}");
}
