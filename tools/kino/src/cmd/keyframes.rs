//! `kino keyframes extract|check|list|author`.
//!
//! The work lives in `kino_keyframes` (and, for `author`, `kino_launch::author`); this module parses arguments,
//! writes files and prints.
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use kino_keyframes::bodies::G1Kinematics;
use kino_keyframes::indicatif::{ProgressBar, ProgressStyle};
use kino_keyframes::library::{Library, LibraryError};
use kino_keyframes::saliency::SaliencyParams;
use kino_keyframes::{plot, process_clip, ExtractOptions};

#[derive(clap::Subcommand)]
pub enum KeyframesCmd {
    /// Extract salient keyframes from clips; write stages, sampling tables (JSON + NPZ) and plots to --out.
    Extract(ExtractArgs),
    /// Validate a keyframe library (a .toml file or a directory of them; default: the embedded G1 library).
    Check(CheckArgs),
    /// List the names of a library by task, in file order.
    List(CheckArgs),
    /// Author the shipped G1 library (keyframes/g1/*.toml): box poses from the box clip's saliency, bucket poses
    /// by IK, locomotion poses; checked before anything is written.
    Author(AuthorArgs),
}

#[derive(clap::Args)]
pub struct AuthorArgs {
    /// Output folder (default: keyframes/g1 of the checkout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct ExtractArgs {
    /// Clips: .npz (BeyondMimic/holosoma), .csv with a time_s header, or LAFAN1-style G1 .csv.
    #[arg(required = true)]
    pub clips: Vec<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Also draw the keyframe-selection figure (<clip>.png).
    #[arg(long)]
    pub plot: bool,
    /// Frame rate, Hz: required meaning for LAFAN CSVs (default 30); overrides the file's rate otherwise.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Saliency parameters (TOML, any subset of the fields of SaliencyParams).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Share of salient goals in the sampling table (default 0.5).
    #[arg(long)]
    pub salient_ratio: Option<f64>,
}

#[derive(clap::Args)]
pub struct CheckArgs {
    /// Library file or directory; the embedded G1 library when omitted.
    pub lib: Option<PathBuf>,
}

/// `--json` (extract): one object {clips: [{path, frames, fps, salient, object_events, t_o}], errors} on stdout.
pub fn run(cmd: KeyframesCmd, json: bool) -> anyhow::Result<()> {
    match cmd {
        KeyframesCmd::Extract(a) => extract(a, json),
        KeyframesCmd::Check(a) => check(a),
        KeyframesCmd::List(a) => list(a),
        KeyframesCmd::Author(a) => author(a),
    }
}

fn author(a: AuthorArgs) -> anyhow::Result<()> {
    let out = a
        .out
        .unwrap_or_else(|| kino_launch::scenario::checkout_dir().join("keyframes/g1"));
    let n = kino_launch::author::author_g1_library(&out)?;
    println!("wrote {n} keyframes to {}", out.display());
    Ok(())
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "clip".into())
}

fn extract(a: ExtractArgs, json: bool) -> anyhow::Result<()> {
    let mut opts = ExtractOptions::default();
    opts.load.fps = a.fps;
    if let Some(p) = &a.params {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        opts.saliency = toml::from_str::<SaliencyParams>(&text)
            .with_context(|| format!("parsing {}", p.display()))?;
    }
    if let Some(r) = a.salient_ratio {
        opts.sampler.salient_ratio = r;
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let bar = ProgressBar::new(a.clips.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} clips {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut fk = G1Kinematics::new();
    let mut summaries = Vec::new();
    let mut failures = Vec::new();
    let mut unlabelled_plot = false;
    for path in &a.clips {
        bar.set_message(path.display().to_string());
        match process_clip(path, &opts, &mut fk) {
            Ok(r) => {
                let s = stem(path);
                let write = |name: String, text: String| -> anyhow::Result<()> {
                    let p = a.out.join(name);
                    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
                };
                write(
                    format!("{s}.extraction.json"),
                    serde_json::to_string(&r.extraction)?,
                )?;
                write(format!("{s}.sampling.json"), r.table.to_json())?;
                r.table
                    .write_npz(&a.out.join(format!("{s}.sampling.npz")))?;
                if a.plot {
                    let title = format!(
                        "{} — {} salient keyframes",
                        path.display(),
                        r.extraction.salient.len()
                    );
                    let rep = plot::plot_extraction(
                        &a.out.join(format!("{s}.png")),
                        &r.extraction,
                        &title,
                        true,
                    )?;
                    unlabelled_plot |= !rep.labelled;
                }
                if !json {
                    bar.println(format!(
                        "{}: {} frames @ {} fps, salient {:?}",
                        path.display(),
                        r.clip.frames(),
                        r.clip.fps,
                        r.extraction.salient
                    ));
                }
                summaries.push(r.summary());
            }
            Err(e) => {
                bar.println(format!("error: {e}"));
                failures.push(e.to_string());
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if unlabelled_plot {
        eprintln!("note: no font found (set KINO_FONT to a .ttf); plots were drawn without text");
    }
    if json {
        println!(
            "{}",
            serde_json::json!({ "clips": summaries, "errors": failures })
        );
    }
    if !failures.is_empty() {
        bail!("{} of {} clips failed", failures.len(), a.clips.len());
    }
    Ok(())
}

fn load_lib(lib: &Option<PathBuf>) -> anyhow::Result<(String, Library)> {
    Ok(match lib {
        Some(p) => (p.display().to_string(), Library::load_unchecked(p)?),
        None => ("embedded G1 library".into(), Library::embedded_g1()),
    })
}

fn check(a: CheckArgs) -> anyhow::Result<()> {
    let (what, lib) = match load_lib(&a.lib) {
        Ok(v) => v,
        Err(e) => match e.downcast_ref::<LibraryError>() {
            Some(LibraryError::Parse { .. }) => {
                eprintln!("{e}");
                bail!("library does not parse");
            }
            _ => return Err(e),
        },
    };
    let issues = lib.check();
    for i in &issues {
        eprintln!("{i}");
    }
    if !issues.is_empty() {
        bail!(
            "{what}: {} problem(s) in {} keyframes",
            issues.len(),
            lib.entries.len()
        );
    }
    println!("{what}: {} keyframes OK", lib.entries.len());
    Ok(())
}

fn list(a: CheckArgs) -> anyhow::Result<()> {
    let (_, lib) = load_lib(&a.lib)?;
    for e in &lib.entries {
        println!(
            "{:<28} {:<7} {:<24} {}",
            e.name,
            e.task.as_str(),
            e.tags.join(","),
            e.description
        );
    }
    Ok(())
}
