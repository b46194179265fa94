//! PNG plot of a plan: the path, its dense samples and the selected goals with their headings (like the
//! right panel of the paper's success-rate figure).
//!
//! Text needs a font. plotters' `ab_glyph` backend loads none by itself, so a TrueType file is looked up
//! at run time (`KINO_FONT`, then common system locations). Without one the plot is drawn without any
//! text (grid, path, samples, goals only) rather than failing.

use crate::geom::Pose2;
use crate::path::Sample;
use crate::planner::Plan;
use kino_plot::colour::{DARK, GREEN, GRID, RED};
use kino_plot::{plotters, DrawError, FONT_FAMILY};
use plotters::prelude::*;
use std::path::{Path as FsPath, PathBuf};

/// The font lookup (`kino_plot`'s).
pub use kino_plot::font;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plot has no samples to draw")]
    Empty,
    #[error(transparent)]
    Draw(#[from] DrawError),
}

/// Whether to draw text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TextMode {
    /// Text when a font can be found, none otherwise.
    Auto,
    /// Never draw text.
    Off,
}

#[derive(Clone, Debug)]
pub struct PlotOptions {
    pub width: u32,
    pub height: u32,
    pub text: TextMode,
}

impl Default for PlotOptions {
    fn default() -> Self {
        Self {
            width: 900,
            height: 800,
            text: TextMode::Auto,
        }
    }
}

/// What was drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotInfo {
    pub text_rendered: bool,
    pub font: Option<PathBuf>,
}

/// Equal-scale axis ranges around all points, for a plotting area of `w` × `h` pixels.
fn ranges(points: impl Iterator<Item = (f64, f64)>, w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let pad = 0.1 * (x1 - x0).max(y1 - y0).max(0.5);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (mut hx, mut hy) = (0.5 * (x1 - x0) + pad, 0.5 * (y1 - y0) + pad);
    // Same metres per pixel on both axes, so arcs look like arcs.
    if hx / w > hy / h {
        hy = hx * h / w;
    } else {
        hx = hy * w / h;
    }
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

/// Draws `plan` (with the planner's dense `samples`, starting at `start`) into the PNG `out`.
pub fn plot_path(
    plan: &Plan,
    samples: &[Sample],
    start: &Pose2,
    out: &FsPath,
    opts: &PlotOptions,
) -> Result<PlotInfo, PlotError> {
    if samples.is_empty() {
        return Err(PlotError::Empty);
    }
    let font = match opts.text {
        TextMode::Auto => font().map(FsPath::to_path_buf),
        TextMode::Off => None,
    };
    let text = font.is_some();
    let draw = kino_plot::draw_error(out);
    let err = |e: &dyn std::fmt::Display| PlotError::Draw(draw(e));

    let (margin, x_area, y_area, caption) = if text {
        (15u32, 40u32, 55u32, 40u32)
    } else {
        (15, 0, 0, 0)
    };
    let plot_w = f64::from(opts.width.saturating_sub(2 * margin + y_area).max(10));
    let plot_h = f64::from(
        opts.height
            .saturating_sub(2 * margin + x_area + caption)
            .max(10),
    );
    let goals = plan.goals.as_slice();
    let pts = samples
        .iter()
        .map(|s| (s.pose.x, s.pose.y))
        .chain(goals.iter().map(|g| (g.x, g.y)));
    let ((x0, x1), (y0, y1)) = ranges(pts, plot_w, plot_h);
    let arrow = 0.06 * (x1 - x0).max(y1 - y0);

    let root = BitMapBackend::new(out, (opts.width, opts.height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .margin(margin)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area);
    if text {
        let title = match plan.path.kind.word() {
            Some(w) => format!(
                "Dubins {w}, {:.2} m, {} goals",
                plan.path.length(),
                goals.len()
            ),
            None => format!("arc, {:.2} m, {} goals", plan.path.length(), goals.len()),
        };
        builder.caption(title, (FONT_FAMILY, 22));
    }
    let mut chart = builder
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(10).y_labels(10).light_line_style(GRID);
    if text {
        mesh.x_desc("x [m]")
            .y_desc("y [m]")
            .label_style((FONT_FAMILY, 14));
    }
    mesh.draw().map_err(|e| err(&e))?;

    // A light, wide path under dark sample dots, so the dense samples stay visible.
    let path_color = RGBColor(158, 202, 225);
    let goal_color = RED;
    let start_color = GREEN;
    let samples_xy: Vec<(f64, f64)> = samples.iter().map(|s| (s.pose.x, s.pose.y)).collect();
    let line = chart
        .draw_series(LineSeries::new(
            samples_xy.iter().copied(),
            path_color.stroke_width(4),
        ))
        .map_err(|e| err(&e))?;
    if text {
        line.label(format!("path ({})", plan.path.kind.name()))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], path_color.stroke_width(4))
            });
    }
    let dots = chart
        .draw_series(samples_xy.iter().map(|&p| Circle::new(p, 1, DARK.filled())))
        .map_err(|e| err(&e))?;
    if text {
        dots.label("dense samples")
            .legend(|(x, y)| Circle::new((x + 10, y), 2, DARK.filled()));
    }

    // Heading arrows: a shaft along the yaw and two barbs at ±150° from it.
    let arrow_lines = |p: &Pose2| -> [Vec<(f64, f64)>; 2] {
        let tip = (p.x + arrow * p.yaw.cos(), p.y + arrow * p.yaw.sin());
        let barb = |da: f64| {
            (
                tip.0 + 0.35 * arrow * (p.yaw + da).cos(),
                tip.1 + 0.35 * arrow * (p.yaw + da).sin(),
            )
        };
        [vec![(p.x, p.y), tip], vec![barb(2.6), tip, barb(-2.6)]]
    };
    for (poses, color, radius) in [
        (std::slice::from_ref(start), start_color, 6),
        (goals, goal_color, 5),
    ] {
        for p in poses {
            for l in arrow_lines(p) {
                chart
                    .draw_series(std::iter::once(PathElement::new(l, color.stroke_width(2))))
                    .map_err(|e| err(&e))?;
            }
        }
        let s = chart
            .draw_series(
                poses
                    .iter()
                    .map(|p| Circle::new((p.x, p.y), radius, color.filled())),
            )
            .map_err(|e| err(&e))?;
        if text {
            let name = if color == start_color {
                "start"
            } else {
                "goals (last = target)"
            };
            s.label(name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT_FAMILY, 14))
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(PlotInfo {
        text_rendered: text,
        font,
    })
}
