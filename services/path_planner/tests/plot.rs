//! The PNG plot: written, decodable size, with text when a font is found.

use kino_path_planner::plot::{font, plot_path, PlotOptions, TextMode};
use kino_path_planner::{Planner, Pose2};

fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |o: usize| u32::from_be_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    (be(16), be(20))
}

fn out_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("kino_path_plot_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn a_dubins_plan_is_plotted_to_a_png_of_the_requested_size_with_text_when_a_font_exists() {
    let start = Pose2::new(0.0, 0.0, -core::f64::consts::FRAC_PI_2);
    let goal = Pose2::new(-1.5, 2.0, 0.5);
    let mut p = Planner::new(Default::default()).unwrap();
    let plan = p.plan(&start, &goal).unwrap();
    let out = out_path("dubins.png");
    let opts = PlotOptions {
        width: 640,
        height: 480,
        text: TextMode::Auto,
    };
    let info = plot_path(&plan, p.samples(), &start, &out, &opts).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(png_size(&bytes), (640, 480));
    // Text is rendered exactly when a font was found and registered.
    assert_eq!(info.text_rendered, font().is_some());
    assert!(
        bytes.len() > 5_000,
        "a plot with content, {} bytes",
        bytes.len()
    );
}

#[test]
fn text_can_be_switched_off() {
    let start = Pose2::new(0.0, 0.0, 0.0);
    let goal = Pose2::new(3.0, 1.0, 0.6);
    let mut p = Planner::new(Default::default()).unwrap();
    let plan = p.plan(&start, &goal).unwrap();
    let out = out_path("arc_no_text.png");
    let info = plot_path(
        &plan,
        p.samples(),
        &start,
        &out,
        &PlotOptions {
            text: TextMode::Off,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!info.text_rendered && info.font.is_none());
    assert_eq!(png_size(&std::fs::read(&out).unwrap()), (900, 800));
}
