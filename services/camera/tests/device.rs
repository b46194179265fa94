//! Opening the camera device: what is not a V4L2 capture device is refused with its path named, by the library
//! and by the `camera` process (this machine has no camera, and no kernel modules for a virtual one).

use kino_camera_service::{CameraError, V4l2Camera};
use std::path::Path;
use std::process::Command;

#[test]
fn a_missing_device_is_an_open_error_that_names_it() {
    let e = V4l2Camera::open(Path::new("/dev/kino-no-such-camera"), 640, 480)
        .err()
        .unwrap();
    assert!(matches!(e, CameraError::Open { .. }), "{e:?}");
    assert!(e.to_string().contains("/dev/kino-no-such-camera"), "{e}");
}

#[test]
fn a_character_device_or_file_that_is_not_v4l2_is_refused_as_such() {
    let dir = std::env::temp_dir().join(format!("kino-camera-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("frames.raw");
    std::fs::write(&file, [0u8; 4096]).unwrap();
    for p in [Path::new("/dev/null"), file.as_path()] {
        let e = V4l2Camera::open(p, 640, 480).err().unwrap();
        assert!(
            matches!(e, CameraError::NotV4l2 { .. }),
            "{}: {e:?}",
            p.display()
        );
        let msg = e.to_string();
        assert!(
            msg.contains(&*p.to_string_lossy()) && msg.contains("not a V4L2 device"),
            "{msg}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_size_larger_than_a_bus_frame_is_refused_before_the_device_is_touched() {
    let e = V4l2Camera::open(Path::new("/dev/kino-no-such-camera"), 1280, 720)
        .err()
        .unwrap();
    assert!(matches!(e, CameraError::TooLarge { .. }), "{e:?}");
}

#[test]
fn the_camera_process_exits_with_an_error_naming_a_device_that_is_not_a_camera() {
    let out = Command::new(env!("CARGO_BIN_EXE_camera"))
        .args(["--root", "kino-camera-test", "--device", "/dev/null"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/null: not a V4L2 device"), "{err}");
}
