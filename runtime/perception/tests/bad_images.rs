//! What the detector refuses: an image of the wrong size, one with no tag, noise, a tag the registry does not
//! know, a partly covered tag — no false object, and every refused detection counted.

use kino_perception::tags::tag36h11;
use kino_perception::{CameraIntrinsics, PerceptionError, Registry, TagDetector};

const W: usize = 640;
const H: usize = 480;

/// A grey canvas with tag `id` drawn at `px` pixels per cell, centred.
fn canvas_with_tag(id: u32, px: usize) -> Vec<u8> {
    let (n, tag) = tag36h11(id).unwrap().scaled(px);
    let mut rgb = vec![200u8; W * H * 3];
    let (x0, y0) = ((W - n) / 2, (H - n) / 2);
    for y in 0..n {
        for x in 0..n {
            let v = tag[y * n + x];
            let i = ((y0 + y) * W + x0 + x) * 3;
            rgb[i..i + 3].copy_from_slice(&[v, v, v]);
        }
    }
    rgb
}

fn detector() -> TagDetector {
    TagDetector::new(CameraIntrinsics::from_fovy(W, H, 45.0), 1).unwrap()
}

#[test]
fn a_frame_of_the_wrong_size_is_an_error_naming_both_sizes() {
    let reg = Registry::task_box();
    let e = detector()
        .detect_rgb(&[0u8; 100], |id| reg.tag_size(id))
        .unwrap_err();
    assert!(
        matches!(
            e,
            PerceptionError::Image {
                width: W,
                height: H,
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string().contains("100 bytes") && e.to_string().contains("921600"),
        "{e}"
    );
}

#[test]
fn a_registered_tag_is_found_and_an_image_without_one_or_of_noise_gives_nothing() {
    let reg = Registry::task_box();
    let mut d = detector();
    let seen = d
        .detect_rgb(&canvas_with_tag(2, 12), |id| reg.tag_size(id))
        .unwrap();
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].id, 2);
    assert!(
        seen[0].translation.z > 0.0,
        "in front of the camera: {:?}",
        seen[0]
    );
    assert!(d
        .detect_rgb(&vec![200u8; W * H * 3], |id| reg.tag_size(id))
        .unwrap()
        .is_empty());
    // Seeded noise (a corrupt frame).
    let mut s = 0x2545f4914f6cdd1du64;
    let noise: Vec<u8> = (0..W * H * 3)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 56) as u8
        })
        .collect();
    assert!(d
        .detect_rgb(&noise, |id| reg.tag_size(id))
        .unwrap()
        .is_empty());
    assert_eq!(d.rejected, 0);
}

#[test]
fn a_tag_the_registry_does_not_know_is_refused_and_counted() {
    let reg = Registry::task_box();
    let mut d = detector();
    let seen = d
        .detect_rgb(&canvas_with_tag(17, 12), |id| reg.tag_size(id))
        .unwrap();
    assert!(seen.is_empty(), "{seen:?}");
    assert_eq!(d.rejected, 1);
}

#[test]
fn a_partly_covered_tag_yields_no_object_of_another_id() {
    let reg = Registry::task_box();
    let mut d = detector();
    let mut rgb = canvas_with_tag(1, 12);
    // A bar over the left third of the tag's data cells.
    let n = 120;
    let (x0, y0) = ((W - n) / 2, (H - n) / 2);
    for y in y0 + 24..y0 + 96 {
        for x in x0 + 24..x0 + 60 {
            let i = (y * W + x) * 3;
            rgb[i..i + 3].copy_from_slice(&[255, 255, 255]);
        }
    }
    let seen = d.detect_rgb(&rgb, |id| reg.tag_size(id)).unwrap();
    assert!(seen.iter().all(|s| s.id == 1), "no false tag: {seen:?}");
    assert!(seen.is_empty(), "a covered tag is not read: {seen:?}");
}
