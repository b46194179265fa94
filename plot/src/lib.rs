//! The plotting helpers every figure of the project shares (keyframe selection, retargeting, paths, recordings,
//! the eval map): `plotters` itself with one set of features, the font lookup, the drawing error and the colours.
//!
//! Text needs a font file: plotters' `ab_glyph` backend loads none by itself. [`font`] registers the first usable
//! one of `KINO_FONT` and [`FONT_CANDIDATES`] under [`FONT_FAMILY`], once per process; without one, figures are
//! drawn without text rather than failing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub use plotters;
use plotters::style::{FontStyle, RGBColor};

/// Font files tried in order after `$KINO_FONT` (Debian/Ubuntu, Fedora, Arch, macOS).
pub const FONT_CANDIDATES: [&str; 8] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/usr/share/fonts/gnu-free/FreeSans.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
];

/// The family name fonts are registered and drawn under.
pub const FONT_FAMILY: &str = "sans-serif";

/// Registers the first usable font once per process; its path, or `None` when there is none.
pub fn font() -> Option<&'static Path> {
    static FONT: OnceLock<Option<PathBuf>> = OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var_os("KINO_FONT").map(PathBuf::from);
        for path in env
            .into_iter()
            .chain(FONT_CANDIDATES.iter().map(PathBuf::from))
        {
            let Ok(bytes) = std::fs::read(&path) else {
                continue;
            };
            // plotters keeps a &'static reference to the font data; leaking the one file read is the intended use.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, bytes).is_ok() {
                return Some(path);
            }
        }
        None
    })
    .as_deref()
}

/// Whether text can be drawn (a font is registered).
pub fn has_font() -> bool {
    font().is_some()
}

/// A PNG drawing area.
pub type Canvas<'a> =
    plotters::drawing::DrawingArea<plotters::backend::BitMapBackend<'a>, plotters::coord::Shift>;

/// A white PNG canvas of `size` pixels at `path`, with `title` (text, size) across the top when one is given
/// (pass one only when [`has_font`]).
pub fn canvas<'a>(
    path: &'a Path,
    size: (u32, u32),
    title: Option<(&str, u32)>,
) -> Result<Canvas<'a>, DrawError> {
    use plotters::prelude::IntoDrawingArea;
    let err = draw_error(path);
    let root = plotters::backend::BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&plotters::style::WHITE).map_err(|e| err(&e))?;
    match title {
        Some((text, px)) => root.titled(text, (FONT_FAMILY, px)).map_err(|e| err(&e)),
        None => Ok(root),
    }
}

/// A figure could not be drawn or written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("drawing {}: {message}", path.display())]
pub struct DrawError {
    pub path: PathBuf,
    pub message: String,
}

/// A `map_err` adaptor for plotters' errors while drawing into `path`.
pub fn draw_error(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> DrawError + '_ {
    move |e| DrawError {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The colours of the figures (matplotlib's tab10, which the paper's figures use, and the greys).
pub mod colour {
    use super::RGBColor;

    pub const BLUE: RGBColor = RGBColor(31, 119, 180);
    pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
    pub const GREEN: RGBColor = RGBColor(44, 160, 44);
    pub const RED: RGBColor = RGBColor(214, 39, 40);
    pub const GREY: RGBColor = RGBColor(170, 170, 170);
    pub const DARK: RGBColor = RGBColor(40, 40, 40);
    /// The light grid lines.
    pub const GRID: RGBColor = RGBColor(235, 235, 235);

    /// The colour map between `a` (t = 0) and `b` (t = 1), linear in each channel; t is clamped to [0, 1].
    pub fn lerp(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
        RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_colour_map_runs_from_one_end_to_the_other_and_clamps() {
        use colour::{lerp, GREEN, RED};
        assert_eq!(lerp(RED, GREEN, 0.0), RED);
        assert_eq!(lerp(RED, GREEN, 1.0), GREEN);
        assert_eq!(lerp(RED, GREEN, 7.0), GREEN);
        assert_eq!(lerp(RED, GREEN, f64::NAN), RED);
        assert_eq!(
            lerp(RGBColor(0, 0, 0), RGBColor(200, 100, 50), 0.5),
            RGBColor(100, 50, 25)
        );
    }

    #[test]
    fn a_drawing_error_names_the_file_and_the_cause() {
        let e = draw_error(Path::new("/tmp/x.png"))(&"backend gone");
        assert_eq!(e.to_string(), "drawing /tmp/x.png: backend gone");
    }
}
