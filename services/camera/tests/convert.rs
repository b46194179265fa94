//! The colour conversion against BT.601's own definition, and the buffer layouts drivers hand over.

use ipc_schemas::CameraFrame;
use kino_camera_service::convert::{to_frame, yuv_to_rgb, Layout, Pixels};

/// ITU-R BT.601's forward transform (Kr 0.299, Kb 0.114) into 8-bit limited range: Y' 16–235, Cb/Cr 16–240.
fn bt601(rgb: [u8; 3]) -> [u8; 3] {
    let [r, g, b] = rgb.map(|c| f64::from(c) / 255.0);
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    let cb = (b - y) / 1.772;
    let cr = (r - y) / 1.402;
    [
        (16.0 + 219.0 * y).round() as u8,
        (128.0 + 224.0 * cb).round() as u8,
        (128.0 + 224.0 * cr).round() as u8,
    ]
}

#[test]
fn bt601_colour_bars_come_back_within_two_levels_of_what_was_encoded() {
    let bars = [
        [255, 255, 255],
        [255, 255, 0],
        [0, 255, 255],
        [0, 255, 0],
        [255, 0, 255],
        [255, 0, 0],
        [0, 0, 255],
        [0, 0, 0],
        [191, 191, 191],
        [40, 120, 200],
    ];
    for rgb in bars {
        let [y, u, v] = bt601(rgb);
        let back = yuv_to_rgb(y, u, v);
        for c in 0..3 {
            assert!(
                (i32::from(back[c]) - i32::from(rgb[c])).abs() <= 2,
                "{rgb:?} → Y'CbCr {:?} → {back:?}",
                [y, u, v]
            );
        }
    }
    // The standard's own figures for 100 % red: Y' 81, Cb 90, Cr 240.
    assert_eq!(bt601([255, 0, 0]), [81, 90, 240]);
}

#[test]
fn values_outside_the_limited_range_clamp_instead_of_wrapping() {
    assert_eq!(yuv_to_rgb(0, 128, 128), [0, 0, 0]);
    assert_eq!(yuv_to_rgb(255, 128, 128), [255, 255, 255]);
    assert_eq!(yuv_to_rgb(255, 255, 255)[0], 255);
    assert_eq!(yuv_to_rgb(0, 0, 0)[2], 0);
}

#[test]
fn each_yuyv_pair_shares_its_chroma_and_padded_rows_are_skipped() {
    // 4×2 pixels, rows padded to 12 bytes (8 of pixels); the padding holds bytes that would show as colour.
    let l = Layout::of(*b"YUYV", 4, 2, 12).unwrap();
    assert_eq!(l.pixels, Pixels::Yuyv);
    let red = bt601([255, 0, 0]);
    let blue = bt601([0, 0, 255]);
    let mut buf = Vec::new();
    // Row 0: a red pair, then a grey pair of two different lumas.
    buf.extend_from_slice(&[red[0], red[1], red[0], red[2], 60, 128, 200, 128]);
    buf.extend_from_slice(&[255, 0, 255, 0]);
    // Row 1 (the last, unpadded): blue, blue.
    buf.extend_from_slice(&[
        blue[0], blue[1], blue[0], blue[2], blue[0], blue[1], blue[0], blue[2],
    ]);
    let mut f = Box::<CameraFrame>::default();
    assert!(to_frame(&l, &buf, &mut f));
    assert_eq!((f.width, f.height), (4, 2));
    let px = |i: usize| [f.data[3 * i], f.data[3 * i + 1], f.data[3 * i + 2]];
    assert_eq!(px(0), px(1));
    assert!(
        px(0)[0] > 250 && px(0)[1] < 3 && px(0)[2] < 3,
        "{:?}",
        px(0)
    );
    assert_eq!(px(2), yuv_to_rgb(60, 128, 128));
    assert_eq!(px(3), yuv_to_rgb(200, 128, 128));
    for i in 4..8 {
        assert!(px(i)[2] > 250 && px(i)[0] < 3, "{:?}", px(i));
    }
    assert_eq!(f.pixels().len(), 4 * 2 * 3);
}

#[test]
fn a_short_buffer_is_refused_and_leaves_the_last_frame_as_it_was() {
    let l = Layout::of(*b"RGB3", 2, 2, 0).unwrap();
    let mut f = Box::<CameraFrame>::default();
    let good: Vec<u8> = (0..12).collect();
    assert!(to_frame(&l, &good, &mut f));
    assert_eq!(f.pixels(), &good[..]);
    assert!(!to_frame(&l, &[9; 11], &mut f));
    assert_eq!(f.pixels(), &good[..]);
}

#[test]
fn formats_the_process_cannot_read_have_no_layout() {
    assert!(Layout::of(*b"MJPG", 640, 480, 0).is_none());
    assert!(
        Layout::of(*b"YUYV", 641, 480, 0).is_none(),
        "odd YUYV width"
    );
    assert!(
        Layout::of(*b"YUYV", 640, 480, 1000).is_none(),
        "stride shorter than a row"
    );
    assert!(Layout::of(*b"RGB3", 0, 480, 0).is_none());
    let l = Layout::of(*b"YUYV", 640, 480, 0).unwrap();
    assert_eq!((l.stride, l.frame_bytes()), (1280, 640 * 480 * 2));
}
