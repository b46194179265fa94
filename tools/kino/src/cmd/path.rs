//! `kino path plan|plot`: thin wrappers over `kino_path_planner`.
use anyhow::{Context, Result};
use kino_path_planner::plot::{plot_path, PlotOptions, TextMode};
use kino_path_planner::{Limits, PlanReport, Planner, Pose2};
use std::path::PathBuf;

/// A pose "x,y,yaw" (metres, metres, radians).
fn parse_pose(s: &str) -> Result<Pose2, kino_robot::spec::SpecError> {
    let [x, y, yaw] = kino_robot::spec::parse_floats::<3>(s)?;
    Ok(Pose2::new(x, y, yaw))
}

/// Planner limits; each one left out takes the paper's default.
#[derive(clap::Args, Clone, Debug)]
pub struct LimitArgs {
    /// Curvature limit, 1/m (default 3; minimum turning radius = 1/K).
    #[arg(long)]
    curvature: Option<f64>,
    /// Dense sampling step, m (default 0.02).
    #[arg(long)]
    step: Option<f64>,
    /// Heading-change limit between consecutive goals, degrees (default 45).
    #[arg(long)]
    max_heading_deg: Option<f64>,
    /// Displacement limit between consecutive goals, m (default 2).
    #[arg(long)]
    max_step_m: Option<f64>,
    /// Arrival-heading tolerance for using the single arc, degrees (default 10).
    #[arg(long)]
    arc_tol_deg: Option<f64>,
}

impl LimitArgs {
    pub fn limits(&self) -> Limits {
        let d = Limits::default();
        Limits {
            max_curvature: self.curvature.unwrap_or(d.max_curvature),
            sample_step_m: self.step.unwrap_or(d.sample_step_m),
            max_heading_change_rad: self
                .max_heading_deg
                .map_or(d.max_heading_change_rad, f64::to_radians),
            max_displacement_m: self.max_step_m.unwrap_or(d.max_displacement_m),
            arc_heading_tol_rad: self
                .arc_tol_deg
                .map_or(d.arc_heading_tol_rad, f64::to_radians),
        }
    }
}

#[derive(clap::Args)]
pub struct PlanArgs {
    /// Start root pose x,y,yaw (m, m, rad), world frame.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    from: Pose2,
    /// Target root pose x,y,yaw (m, m, rad), world frame.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    to: Pose2,
    #[command(flatten)]
    limits: LimitArgs,
}

#[derive(clap::Args)]
pub struct PlotArgs {
    /// Start root pose x,y,yaw (m, m, rad).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    from: Pose2,
    /// Target root pose x,y,yaw (m, m, rad).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    to: Pose2,
    /// Output PNG.
    #[arg(long, default_value = "path.png")]
    out: PathBuf,
    #[command(flatten)]
    limits: LimitArgs,
    #[arg(long, default_value_t = 900)]
    width: u32,
    #[arg(long, default_value_t = 800)]
    height: u32,
    /// Draw no text even when a font is available.
    #[arg(long)]
    no_text: bool,
}

#[derive(clap::Subcommand)]
pub enum PathCmd {
    /// Plan from one root pose to another and print the path and its goals.
    Plan(PlanArgs),
    /// Plot the path, its dense samples and the goals with headings to a PNG.
    Plot(PlotArgs),
}

/// `--json`: one JSON object (kind, word, segments, length_m, goals).
pub fn run(c: PathCmd, json: bool) -> Result<()> {
    match c {
        PathCmd::Plan(a) => {
            let mut planner = Planner::new(a.limits.limits()).context("limits")?;
            let plan = planner.plan(&a.from, &a.to).context("planning")?;
            let r = PlanReport::new(&plan);
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "{} {} length {:.3} m, segments {:?} m",
                    r.kind,
                    r.word.as_deref().unwrap_or(""),
                    r.length_m,
                    r.segments
                );
                for (i, g) in r.goals.iter().enumerate() {
                    println!("goal {i}: x {:.3} y {:.3} yaw {:.4}", g[0], g[1], g[2]);
                }
            }
            Ok(())
        }
        PathCmd::Plot(a) => {
            let mut planner = Planner::new(a.limits.limits()).context("limits")?;
            let plan = planner.plan(&a.from, &a.to).context("planning")?;
            let opts = PlotOptions {
                width: a.width,
                height: a.height,
                text: if a.no_text {
                    TextMode::Off
                } else {
                    TextMode::Auto
                },
            };
            let info = plot_path(&plan, planner.samples(), &a.from, &a.out, &opts)?;
            match &info.font {
                Some(f) => eprintln!("wrote {} (text with {})", a.out.display(), f.display()),
                None => eprintln!(
                    "wrote {} (no text: no font found or --no-text)",
                    a.out.display()
                ),
            }
            Ok(())
        }
    }
}
