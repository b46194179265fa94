//! A process that never registers a font still plots: with text off nothing asks plotters for a glyph.
//! (Its own test binary, so no other test has registered a font in this process.)

use kino_path_planner::plot::{plot_path, PlotOptions, TextMode};
use kino_path_planner::{Planner, Pose2};

#[test]
fn plotting_without_any_registered_font_succeeds() {
    let start = Pose2::new(1.0, 1.0, 2.0);
    let goal = Pose2::new(1.2, 0.8, -1.0);
    let mut p = Planner::new(Default::default()).unwrap();
    let plan = p.plan(&start, &goal).unwrap();
    let out = std::env::temp_dir().join(format!("kino_path_nofont_{}.png", std::process::id()));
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
    assert!(!info.text_rendered);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..4], b"\x89PNG");
    std::fs::remove_file(&out).unwrap();
}
