//! The retargeting figure (like the paper's): the skeleton before and after retargeting next to the source
//! and target boxes, in a side view (x–z) and a top view (x–y).

use crate::retarget::Keyframe;
use crate::transform::BoxFrame;
use glam::DVec3;
use kino_plot::colour::{BLUE, GRID, RED};
use kino_plot::{plotters, DrawError, FONT_FAMILY};
use kino_robot::Model;
use plotters::prelude::*;
use std::path::Path;

/// Why the figure could not be drawn.
pub type PlotError = DrawError;

/// Segments (parent → child body origins, plus body → site for the IK sites) of a keyframe's skeleton.
fn skeleton(model: &Model, k: &Keyframe) -> Vec<(DVec3, DVec3)> {
    let mut kin = model.kinematics();
    model.forward(&k.qpos(), &mut kin);
    let mut segs: Vec<(DVec3, DVec3)> = model
        .bodies
        .iter()
        .enumerate()
        .filter_map(|(i, b)| b.parent.map(|p| (kin.body_pos[p], kin.body_pos[i])))
        .collect();
    for name in ["left_foot", "right_foot", "left_palm", "right_palm"] {
        if let Some(s) = model.site(name) {
            segs.push((kin.body_pos[model.sites[s].body], kin.site_pos[s]));
        }
    }
    segs
}

/// The 12 edges of a box.
fn box_edges(b: &BoxFrame) -> Vec<(DVec3, DVec3)> {
    let corner = |i: usize| {
        let s = DVec3::new(
            if i & 1 == 0 { -1.0 } else { 1.0 },
            if i & 2 == 0 { -1.0 } else { 1.0 },
            if i & 4 == 0 { -1.0 } else { 1.0 },
        );
        b.denormalised(s)
    };
    let mut e = Vec::with_capacity(12);
    for i in 0..8 {
        for bit in [1, 2, 4] {
            if i & bit == 0 {
                e.push((corner(i), corner(i | bit)));
            }
        }
    }
    e
}

/// A panel: caption, projection to the plane, x range, y range.
type View = (
    &'static str,
    fn(DVec3) -> (f64, f64),
    (f64, f64),
    (f64, f64),
);

/// Draws `before` with the source box and `after` with the target box, side and top views, into a PNG.
pub fn plot_retarget(
    path: &Path,
    model: &Model,
    before: &Keyframe,
    source: Option<&BoxFrame>,
    after: &Keyframe,
    target: Option<&BoxFrame>,
    title: &str,
) -> Result<(), PlotError> {
    let err = |m: String| PlotError {
        path: path.to_path_buf(),
        message: m,
    };
    let labelled = kino_plot::has_font();
    let sk_before = skeleton(model, before);
    let sk_after = skeleton(model, after);
    let bx_before = source.map(box_edges).unwrap_or_default();
    let bx_after = target.map(box_edges).unwrap_or_default();
    let all: Vec<DVec3> = [&sk_before, &sk_after, &bx_before, &bx_after]
        .iter()
        .flat_map(|v| v.iter().flat_map(|&(a, b)| [a, b]))
        .collect();
    let lo = all
        .iter()
        .fold(DVec3::splat(f64::INFINITY), |m, p| m.min(*p))
        - DVec3::splat(0.1);
    let hi = all
        .iter()
        .fold(DVec3::splat(f64::NEG_INFINITY), |m, p| m.max(*p))
        + DVec3::splat(0.1);
    let lo = DVec3::new(lo.x, lo.y, lo.z.min(0.0));

    let root = kino_plot::canvas(path, (1400, 700), labelled.then_some((title, 22)))?;
    let panels = root.split_evenly((1, 2));
    const BEFORE: RGBColor = BLUE;
    const AFTER: RGBColor = RED;
    const SRC_BOX: RGBColor = RGBColor(120, 160, 200);
    const DST_BOX: RGBColor = RGBColor(230, 140, 60);
    // Side view: x horizontal, z up. Top view: x horizontal, y up. Equal scales so the body is not distorted.
    let views: [View; 2] = [
        (
            "side view (x–z)",
            |p: DVec3| (p.x, p.z),
            (lo.x, hi.x),
            (lo.z, hi.z),
        ),
        (
            "top view (x–y)",
            |p: DVec3| (p.x, p.y),
            (lo.x, hi.x),
            (lo.y, hi.y),
        ),
    ];
    for (panel, (caption, proj, xr, yr)) in panels.iter().zip(views) {
        let span = (xr.1 - xr.0).max(yr.1 - yr.0);
        let (cx, cy) = ((xr.0 + xr.1) / 2.0, (yr.0 + yr.1) / 2.0);
        let mut b = ChartBuilder::on(panel);
        b.margin(15);
        if labelled {
            b.caption(caption, (FONT_FAMILY, 18))
                .x_label_area_size(30)
                .y_label_area_size(45);
        }
        let mut chart = b
            .build_cartesian_2d(
                (cx - span / 2.0)..(cx + span / 2.0),
                (cy - span / 2.0)..(cy + span / 2.0),
            )
            .map_err(|e| err(e.to_string()))?;
        {
            let mut mesh = chart.configure_mesh();
            mesh.light_line_style(GRID);
            if !labelled {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(|e| err(e.to_string()))?;
        }
        let mut draw = |segs: &[(DVec3, DVec3)],
                        color: RGBColor,
                        width: u32,
                        label: &str|
         -> Result<(), PlotError> {
            let series = chart
                .draw_series(segs.iter().map(|&(a, b)| {
                    PathElement::new(vec![proj(a), proj(b)], color.stroke_width(width))
                }))
                .map_err(|e| err(e.to_string()))?;
            if labelled && !label.is_empty() {
                series.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            }
            Ok(())
        };
        draw(&bx_before, SRC_BOX, 1, "source box")?;
        draw(&bx_after, DST_BOX, 2, "target box")?;
        draw(&sk_before, BEFORE, 2, "keyframe K")?;
        draw(&sk_after, AFTER, 3, "retargeted K*")?;
        if labelled {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
