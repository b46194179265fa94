//! `kino plot`: a PNG line plot of one numeric field of one recorded topic against time.
//!
//! Text needs a TrueType font (plotters' `ab_glyph` backend loads none itself): `KINO_FONT` or a common system
//! location. Without one the plot is drawn without labels rather than failing.

use crate::read::Series;
use kino_plot::{plotters, DrawError, FONT_FAMILY};
use plotters::prelude::*;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{topic} has no numeric values at {field} ({skipped} messages without one)")]
    Empty {
        topic: String,
        field: String,
        skipped: u64,
    },
    #[error(transparent)]
    Draw(#[from] DrawError),
}

/// Draws `s` into the PNG `out` (width × height pixels). Returns whether labels were drawn.
pub fn plot_series(s: &Series, out: &Path, width: u32, height: u32) -> Result<bool, PlotError> {
    if s.points.is_empty() {
        return Err(PlotError::Empty {
            topic: s.topic.clone(),
            field: s.field.clone(),
            skipped: s.skipped,
        });
    }
    let draw = kino_plot::draw_error(out);
    let err = |e: &dyn std::fmt::Display| PlotError::Draw(draw(e));
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in &s.points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-6);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let text = kino_plot::has_font();
    let root = BitMapBackend::new(out, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut b = ChartBuilder::on(&root);
    b.margin(15);
    if text {
        b.caption(format!("{} {}", s.topic, s.field), (FONT_FAMILY, 20))
            .x_label_area_size(35)
            .y_label_area_size(60);
    }
    let mut chart = b.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| err(&e))?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("time since start (s)").y_desc(s.field.as_str());
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new(s.points.iter().copied(), &BLUE))
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(text)
}
