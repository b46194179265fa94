//! The paper's keyframe-selection figure, as a PNG: (1) raw and low-passed Γ(t) with the salient keyframes,
//! (2) candidates P_Γ, (3) candidates after the periodic-leg filter P̃_Γ (removed ones crossed), (4) object
//! height with the object events P_o and T_o.
//!
//! Text needs a font file: `KINO_FONT` (a .ttf/.otf path) or one of [`kino_plot::FONT_CANDIDATES`]. Without one the
//! figure is drawn without any text (curves, markers and grid only) and [`PlotReport::labelled`] is false.

use std::path::Path;

use kino_plot::colour::{BLUE, GREEN, GREY, GRID, ORANGE, RED};
use kino_plot::plotters;
use kino_plot::{DrawError, FONT_FAMILY};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::saliency::Extraction;

/// Whether a font is registered (`kino_plot`'s lookup), for callers that draw with the same plotters.
pub use kino_plot::has_font as ensure_font;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error(transparent)]
    Draw(#[from] DrawError),
}

/// What was drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotReport {
    /// Whether a font was available (axis labels, captions, legend).
    pub labelled: bool,
    pub width: u32,
    pub height: u32,
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draw the figure for one extraction into `path` (PNG). `labels = false` draws no text even with a font.
pub fn plot_extraction(
    path: &Path,
    e: &Extraction,
    title: &str,
    labels: bool,
) -> Result<PlotReport, PlotError> {
    let labelled = labels && ensure_font();
    let (width, height) = (1200u32, 1100u32);
    let err = |m: String| {
        PlotError::Draw(DrawError {
            path: path.to_path_buf(),
            message: m,
        })
    };
    let root = kino_plot::canvas(path, (width, height), labelled.then_some((title, 24)))?;
    let panels = root.split_evenly((4, 1));
    let t_end = (e.frames.saturating_sub(1)) as f64 / e.fps;
    let ts = |i: usize| i as f64 / e.fps;
    let gmax = e
        .gamma_raw
        .iter()
        .chain(&e.gamma_filtered)
        .fold(1e-9_f64, |m, &v| m.max(v))
        * 1.05;
    let fmax = e.gamma_filtered.iter().fold(1e-9_f64, |m, &v| m.max(v)) * 1.1;

    let draw = |idx: usize,
                caption: &str,
                y_desc: &str,
                y_max: f64,
                f: &mut dyn FnMut(&mut Chart<'_, '_>) -> Result<(), String>|
     -> Result<(), PlotError> {
        let area = &panels[idx];
        let mut b = ChartBuilder::on(area);
        b.margin(12);
        if labelled {
            b.caption(caption, (FONT_FAMILY, 18))
                .x_label_area_size(34)
                .y_label_area_size(60);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..t_end.max(1e-3), 0.0..y_max)
            .map_err(|x| err(x.to_string()))?;
        {
            let mut mesh = chart.configure_mesh();
            mesh.light_line_style(GRID);
            if labelled {
                mesh.x_desc("time [s]").y_desc(y_desc);
            } else {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(|x| err(x.to_string()))?;
        }
        f(&mut chart).map_err(err)?;
        if labelled {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|x| err(x.to_string()))?;
        }
        Ok(())
    };

    let line = |v: &[f64]| {
        v.iter()
            .enumerate()
            .map(|(i, &y)| (ts(i), y))
            .collect::<Vec<_>>()
    };
    fn s<T, E: std::fmt::Display>(r: Result<T, E>) -> Result<(), String> {
        r.map(|_| ()).map_err(|x| x.to_string())
    }

    // 1: Γ raw + filtered, salient keyframes.
    draw(
        0,
        "Γ(t) = Σ‖p̈_j‖: raw, low-passed, salient keyframes",
        "m/s²",
        gmax,
        &mut |c| {
            s(
                c.draw_series(LineSeries::new(line(&e.gamma_raw), GREY.stroke_width(1)))
                    .map(|a| {
                        a.label("raw Γ")
                            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREY));
                    }),
            )?;
            s(c.draw_series(LineSeries::new(
                line(&e.gamma_filtered),
                BLUE.stroke_width(2),
            ))
            .map(|a| {
                a.label("LPF[Γ]")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
            }))?;
            for &k in &e.salient {
                s(c.draw_series(LineSeries::new(
                    vec![(ts(k), 0.0), (ts(k), gmax)],
                    RED.mix(0.5).stroke_width(1),
                )))?;
            }
            s(c.draw_series(
                e.salient
                    .iter()
                    .map(|&k| Circle::new((ts(k), e.gamma_filtered[k]), 6, RED.filled())),
            )
            .map(|a| {
                a.label("P_salient")
                    .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.filled()));
            }))?;
            Ok(())
        },
    )?;

    // 2: P_Γ.
    draw(
        1,
        "candidates P_Γ: local maxima of LPF[Γ]",
        "m/s²",
        fmax,
        &mut |c| {
            s(c.draw_series(LineSeries::new(
                line(&e.gamma_filtered),
                BLUE.stroke_width(2),
            )))?;
            s(c.draw_series(
                e.candidates.iter().map(|&k| {
                    TriangleMarker::new((ts(k), e.gamma_filtered[k]), 8, ORANGE.filled())
                }),
            )
            .map(|a| {
                a.label("P_Γ")
                    .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, ORANGE.filled()));
            }))?;
            Ok(())
        },
    )?;

    // 3: P̃_Γ with the leg profiles.
    let lmax = e
        .leg_left
        .iter()
        .chain(&e.leg_right)
        .chain(&e.gamma_filtered)
        .fold(1e-9_f64, |m, &v| m.max(v))
        * 1.1;
    draw(
        2,
        "after the periodic-leg filter P̃_Γ (× removed), leg profiles",
        "m/s²",
        lmax,
        &mut |c| {
            s(c.draw_series(LineSeries::new(
                line(&e.leg_left),
                GREEN.mix(0.7).stroke_width(1),
            ))
            .map(|a| {
                a.label("left leg")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
            }))?;
            s(c.draw_series(LineSeries::new(
                line(&e.leg_right),
                ORANGE.mix(0.7).stroke_width(1),
            ))
            .map(|a| {
                a.label("right leg")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ORANGE));
            }))?;
            s(c.draw_series(LineSeries::new(
                line(&e.gamma_filtered),
                BLUE.stroke_width(2),
            )))?;
            let removed: Vec<usize> = e
                .leg_scores
                .iter()
                .filter(|l| l.removed)
                .map(|l| l.frame)
                .collect();
            s(c.draw_series(
                removed
                    .iter()
                    .map(|&k| Cross::new((ts(k), e.gamma_filtered[k]), 7, BLACK.stroke_width(2))),
            )
            .map(|a| {
                a.label("removed")
                    .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK.stroke_width(2)));
            }))?;
            s(c.draw_series(
                e.after_leg_filter
                    .iter()
                    .map(|&k| Circle::new((ts(k), e.gamma_filtered[k]), 6, RED.filled())),
            )
            .map(|a| {
                a.label("P̃_Γ")
                    .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.filled()));
            }))?;
            Ok(())
        },
    )?;

    // 4: object height and events.
    match &e.object {
        Some(o) => {
            let hmax = o.height.iter().fold(1e-3_f64, |m, &v| m.max(v)) * 1.15;
            draw(3, "object height, events P_o, T_o", "m", hmax, &mut |c| {
                s(
                    c.draw_series(LineSeries::new(line(&o.height), BLUE.stroke_width(2)))
                        .map(|a| {
                            a.label("object z")
                                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
                        }),
                )?;
                if let Some(to) = o.t_o {
                    s(c.draw_series(LineSeries::new(
                        vec![(ts(to), 0.0), (ts(to), hmax)],
                        GREEN.stroke_width(2),
                    ))
                    .map(|a| {
                        a.label("T_o")
                            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
                    }))?;
                }
                s(c.draw_series(
                    o.events
                        .iter()
                        .map(|&k| TriangleMarker::new((ts(k), o.height[k]), 8, ORANGE.filled())),
                )
                .map(|a| {
                    a.label("P_o")
                        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, ORANGE.filled()));
                }))?;
                s(c.draw_series(
                    e.object_new
                        .iter()
                        .map(|&k| Circle::new((ts(k), o.height[k]), 6, RED.filled())),
                )
                .map(|a| {
                    a.label("P_o^new")
                        .legend(|(x, y)| Circle::new((x + 10, y), 5, RED.filled()));
                }))?;
                Ok(())
            })?;
        }
        None => {
            draw(3, "no object in this clip", "m", 1.0, &mut |_| Ok(()))?;
        }
    }
    root.present().map_err(|x| err(x.to_string()))?;
    Ok(PlotReport {
        labelled,
        width,
        height,
    })
}
