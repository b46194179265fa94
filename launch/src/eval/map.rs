//! The success-rate map of `kino eval --map-out FILE.png`, as in the paper's success-rate figure (left panel:
//! success rate of the box task per placement position, success = object within 0.3 m of the target). The object
//! starts at [`MAP_OBJECT_AT`] (as in `kino demo`); every cell of the grid runs K trials through the same trial
//! runner as the random trials, one after the other.

use std::path::Path;

use kino_plot::plotters::prelude::*;
use kino_plot::plotters::style::text_anchor::{HPos, Pos, VPos};
use kino_plot::{draw_error, DrawError};
use serde::Serialize;

use super::grid::{grid_cells, CellResult, GridSpec};
use super::{run_trial, EvalReport, Layout, Tally, TrialSetup};

/// Where the object starts for the map (`kino demo`'s default).
pub const MAP_OBJECT_AT: [f64; 2] = [1.5, 0.0];
/// Size of the PNG, pixels.
pub const MAP_SIZE: (u32, u32) = (900, 850);
/// The planner the trials run with (`kino demo`'s default).
pub const PLANNER: &str = "builtin";

/// Viridis, linearly interpolated between five of its stops; `t` in 0..1.
pub fn colour(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = t * (STOPS.len() - 1) as f64;
    let i = (s.floor() as usize).min(STOPS.len() - 2);
    let stop = |(r, g, b): (f64, f64, f64)| RGBColor(r as u8, g as u8, b as u8);
    kino_plot::colour::lerp(stop(STOPS[i]), stop(STOPS[i + 1]), s - i as f64)
}

/// What the map shows besides the cells.
pub struct MapLabels<'a> {
    pub object: &'a str,
    pub trials_per_cell: usize,
    pub planner: &'a str,
}

/// Draws the map into the PNG `out` ([`MAP_SIZE`]). Returns whether text was drawn (a font was found).
pub fn render_map(
    out: &Path,
    object_xy: [f64; 2],
    spec: &GridSpec,
    cells: &[CellResult],
    labels: &MapLabels,
) -> Result<bool, DrawError> {
    let err = draw_error(out);
    let text = kino_plot::has_font();
    let (w, h) = MAP_SIZE;
    let root = BitMapBackend::new(out, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (head, body) = root.split_vertically(100);
    let (map_area, bar_area) = body.split_horizontally(w - 130);
    if text {
        let centre = Pos::new(HPos::Center, VPos::Top);
        let trials = if labels.trials_per_cell == 1 {
            "1 trial".to_string()
        } else {
            format!("{} trials", labels.trials_per_cell)
        };
        head.draw(&Text::new(
            format!(
                "Success-rate map: {}, {trials} per cell, planner {}",
                labels.object, labels.planner
            ),
            (w as i32 / 2, 12),
            ("sans-serif", 24).into_font().color(&BLACK).pos(centre),
        ))
        .map_err(|e| err(&e))?;
        head.draw(&Text::new(
            "kinematic plant: measures the planning stack, not a policy \u{2014} success: object within 0.3 m of the target",
            (w as i32 / 2, 44),
            ("sans-serif", 15).into_font().color(&BLACK).pos(centre),
        ))
        .map_err(|e| err(&e))?;
        head.draw(&Text::new(
            format!(
                "targets: the cell centres (×); red circles: {:.1} m and {:.1} m from the {} (the target range); grey: not run",
                spec.min_m, spec.max_m, labels.object
            ),
            (w as i32 / 2, 70),
            ("sans-serif", 14)
                .into_font()
                .color(&RGBColor(80, 80, 80))
                .pos(centre),
        ))
        .map_err(|e| err(&e))?;
    }

    let (x0, x1) = (object_xy[0] - spec.half_m, object_xy[0] + spec.half_m);
    let (y0, y1) = (object_xy[1] - spec.half_m, object_xy[1] + spec.half_m);
    let mut b = ChartBuilder::on(&map_area);
    b.margin(15).margin_top(5);
    if text {
        b.x_label_area_size(45).y_label_area_size(60);
    }
    let mut chart = b.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| err(&e))?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh();
    if text {
        mesh.x_desc("target x (m)")
            .y_desc("target y (m)")
            .x_label_formatter(&|v| format!("{v:.1}"))
            .y_label_formatter(&|v| format!("{v:.1}"))
            .label_style(("sans-serif", 15));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(|e| err(&e))?;

    // Every cell: grey where not run (out of range), else its success rate.
    let c = spec.cell_m();
    let run: std::collections::HashMap<(usize, usize), &CellResult> =
        cells.iter().map(|r| ((r.cell.ix, r.cell.iy), r)).collect();
    let mut counts = Vec::new();
    let mut targets = Vec::new();
    for iy in 0..spec.n {
        for ix in 0..spec.n {
            let o = spec.offset(ix, iy);
            let (cx, cy) = (object_xy[0] + o[0], object_xy[1] + o[1]);
            let corners = [(cx - c / 2.0, cy - c / 2.0), (cx + c / 2.0, cy + c / 2.0)];
            let fill = run
                .get(&(ix, iy))
                .map(|r| colour(r.rate()))
                .unwrap_or(RGBColor(232, 232, 232));
            chart
                .draw_series([
                    Rectangle::new(corners, fill.filled()),
                    Rectangle::new(corners, WHITE.stroke_width(2)),
                ])
                .map_err(|e| err(&e))?;
            if !text {
                continue;
            }
            let (label, ink) = match run.get(&(ix, iy)) {
                Some(r) => (
                    format!("{}/{}", r.successes, r.trials),
                    if r.rate() < 0.6 { WHITE } else { BLACK },
                ),
                None => ("not run".to_string(), RGBColor(140, 140, 140)),
            };
            // Above the centre (the target, marked with a cross), clear of the markers below it.
            if run.contains_key(&(ix, iy)) {
                targets.push(Cross::new((cx, cy), 4, ink.stroke_width(2)));
            }
            counts.push((label, (cx, cy + 0.3 * c), ink));
        }
    }

    // The target range (0.2 and 2.0 m around the object).
    for r in [spec.min_m, spec.max_m] {
        let ring = (0..=180).map(|i| {
            let a = i as f64 / 180.0 * std::f64::consts::TAU;
            (object_xy[0] + r * a.cos(), object_xy[1] + r * a.sin())
        });
        chart
            .draw_series(LineSeries::new(
                ring.filter(|&(x, y)| x >= x0 && x <= x1 && y >= y0 && y <= y1),
                RGBColor(200, 30, 30).stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
    }
    // Each cell's target and successes / trials, over the rings.
    chart.draw_series(targets).map_err(|e| err(&e))?;
    chart
        .draw_series(counts.into_iter().map(|(label, at, ink)| {
            Text::new(
                label,
                at,
                ("sans-serif", 18)
                    .into_font()
                    .color(&ink)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
            )
        }))
        .map_err(|e| err(&e))?;

    // The object's start and the robot's start (the plant starts the robot at the origin, facing +x).
    let label_font = ("sans-serif", 15).into_font().color(&BLACK);
    chart
        .draw_series([EmptyElement::at((object_xy[0], object_xy[1]))
            + Rectangle::new([(-8, -8), (8, 8)], WHITE.filled())
            + Rectangle::new([(-8, -8), (8, 8)], BLACK.stroke_width(3))])
        .map_err(|e| err(&e))?;
    let robot = (0.0, 0.0);
    let robot_in = robot.0 >= x0 && robot.0 <= x1 && robot.1 >= y0 && robot.1 <= y1;
    if robot_in {
        chart
            .draw_series([TriangleMarker::new(robot, 9, RED.filled())])
            .map_err(|e| err(&e))?;
    }
    if text {
        // Centred under the marker, on a white backing so that it reads on any cell colour.
        let tag = |at: (f64, f64), s: String| {
            let (tw, th) = label_font
                .font
                .box_size(&s)
                .unwrap_or((8 * s.len() as u32, 15));
            let (tw, th) = (tw as i32, th as i32);
            let (dx, dy) = (-tw / 2, 13);
            EmptyElement::at(at)
                + Rectangle::new(
                    [(dx - 3, dy - 2), (dx + tw + 3, dy + th + 2)],
                    WHITE.mix(0.85).filled(),
                )
                + Text::new(s, (dx, dy), label_font.clone())
        };
        let name = format!(
            "{} start ({:.1}, {:.1})",
            labels.object, object_xy[0], object_xy[1]
        );
        chart
            .draw_series([tag((object_xy[0], object_xy[1]), name)])
            .map_err(|e| err(&e))?;
        if robot_in {
            chart
                .draw_series([tag(robot, "robot start (0, 0)".to_string())])
                .map_err(|e| err(&e))?;
        }
    }

    // The colour bar.
    let mut b = ChartBuilder::on(&bar_area);
    b.margin_top(5)
        .margin_left(10)
        .margin_right(15)
        .margin_bottom(15);
    if text {
        b.x_label_area_size(45)
            .set_label_area_size(LabelAreaPosition::Right, 70);
    }
    let mut bar = b
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(|e| err(&e))?;
    let mut mesh = bar.configure_mesh();
    mesh.disable_mesh().disable_x_axis().y_labels(6);
    if text {
        mesh.y_desc("success rate")
            .y_label_formatter(&|v| format!("{v:.1}"))
            .label_style(("sans-serif", 15));
    } else {
        mesh.disable_y_axis();
    }
    mesh.draw().map_err(|e| err(&e))?;
    let steps = 100;
    bar.draw_series((0..steps).map(|i| {
        let (a, b) = (i as f64 / steps as f64, (i + 1) as f64 / steps as f64);
        // The ends are exactly the scale's ends.
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            colour(i as f64 / (steps - 1) as f64).filled(),
        )
    }))
    .map_err(|e| err(&e))?;
    bar.draw_series([Rectangle::new(
        [(0.0, 0.0), (1.0, 1.0)],
        BLACK.stroke_width(1),
    )])
    .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(text)
}

/// One cell of the map summary.
#[derive(Debug, Clone, Serialize)]
pub struct CellSummary {
    pub target: [f64; 2],
    pub offset: [f64; 2],
    pub trials: usize,
    pub successes: usize,
    pub rate: f64,
}

/// The `map` member of `kino eval --map-out --json`.
#[derive(Debug, Clone, Serialize)]
pub struct MapSummary {
    pub png: String,
    pub grid: usize,
    pub trials_per_cell: usize,
    pub object_at: [f64; 2],
    pub half_width_m: f64,
    pub target_range_m: [f64; 2],
    pub size: [u32; 2],
    pub labelled: bool,
    pub cells: Vec<CellSummary>,
}

/// Runs `trials_per_cell` trials at each in-range cell of a `grid` × `grid` map and draws it into `png`;
/// `progress` sees each trial with the run directory holding its logs (kept for failed trials only).
pub fn run_map(
    kino: &Path,
    setup: TrialSetup,
    grid: usize,
    trials_per_cell: usize,
    png: &Path,
    mut progress: impl FnMut(usize, &Layout, bool, &Path),
) -> Result<EvalReport, DrawError> {
    let obj = MAP_OBJECT_AT;
    let spec = GridSpec::paper(grid);
    let mut tally = Tally::default();
    let mut done = Vec::new();
    for cell in grid_cells(obj, &spec) {
        let mut successes = 0;
        for _ in 0..trials_per_cell {
            let trial = tally.rows.len();
            let run_dir =
                std::env::temp_dir().join(format!("kino-eval-map-{}-{trial}", std::process::id()));
            let layout = Layout {
                object: obj,
                target: cell.target,
            };
            let r = run_trial(kino, setup, layout, &run_dir);
            successes += r.success as usize;
            tally.add(layout, &r);
            if r.success {
                // Keep the logs of failed trials only.
                let _ = std::fs::remove_dir_all(&run_dir);
            }
            progress(trial, &layout, r.success, &run_dir);
        }
        done.push(CellResult {
            cell,
            trials: trials_per_cell,
            successes,
        });
    }
    let labels = MapLabels {
        object: setup.object.name(),
        trials_per_cell,
        planner: PLANNER,
    };
    let labelled = render_map(png, obj, &spec, &done, &labels)?;
    let trials = tally.rows.len();
    Ok(EvalReport {
        map: Some(MapSummary {
            png: png.display().to_string(),
            grid,
            trials_per_cell,
            object_at: obj,
            half_width_m: spec.half_m,
            target_range_m: [spec.min_m, spec.max_m],
            size: [MAP_SIZE.0, MAP_SIZE.1],
            labelled,
            cells: done
                .iter()
                .map(|r| CellSummary {
                    target: r.cell.target,
                    offset: r.cell.offset,
                    trials: r.trials,
                    successes: r.successes,
                    rate: r.rate(),
                })
                .collect(),
        }),
        ..tally.report(trials, setup.sim)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::grid::{grid_cells, CellResult, GridSpec};

    #[test]
    fn render_map_draws_cells_scale_and_markers() {
        // A 5×5 map with rates from 0 to 1, without running trials.
        let spec = GridSpec::paper(5);
        let cells: Vec<CellResult> = grid_cells(MAP_OBJECT_AT, &spec)
            .into_iter()
            .enumerate()
            .map(|(i, cell)| CellResult {
                cell,
                trials: 4,
                successes: i % 5,
            })
            .collect();
        let out =
            std::env::temp_dir().join(format!("kino-eval-map-unit-{}.png", std::process::id()));
        let labels = MapLabels {
            object: "box",
            trials_per_cell: 4,
            planner: PLANNER,
        };
        render_map(&out, MAP_OBJECT_AT, &spec, &cells, &labels).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), MAP_SIZE);
        let has = |c: RGBColor| img.pixels().any(|p| p.0 == [c.0, c.1, c.2]);
        for rate in [0.0, 0.25, 0.5, 0.75, 1.0] {
            assert!(has(colour(rate)), "no cell or bar pixel of rate {rate}");
        }
        assert!(has(RGBColor(232, 232, 232)), "the cells not run are grey");
        if std::env::var_os("KINO_KEEP_PLOTS").is_none() {
            let _ = std::fs::remove_file(&out);
        } else {
            eprintln!("map: {}", out.display());
        }
    }

    #[test]
    fn colour_scale_runs_from_dark_to_bright() {
        let (lo, hi) = (colour(0.0), colour(1.0));
        assert_eq!((lo.0, lo.1, lo.2), (68, 1, 84));
        assert_eq!((hi.0, hi.1, hi.2), (253, 231, 37));
        assert_eq!(colour(f64::NAN), lo);
        assert_eq!(colour(2.0), hi);
    }
}
