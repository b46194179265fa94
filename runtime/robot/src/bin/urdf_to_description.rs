//! Writes the project's compact robot description (TOML) from a URDF.
//!
//! `urdf_to_description URDF [--g1-sites] [--site NAME@BODY=x,y,z]... [-o OUT]`
//! `--g1-sites` adds the G1 sole and palm sites (mjlab's, which the URDF lacks). The shipped
//! `data/g1_29dof.toml` is `urdf_to_description g1_29dof_rev_1_0.urdf --g1-sites`.
use kino_robot::{g1_extra_sites, Description, SiteDesc};
use std::path::PathBuf;
use std::process::ExitCode;

fn parse_site(s: &str) -> Result<SiteDesc, String> {
    let (name, rest) = s
        .split_once('@')
        .ok_or_else(|| format!("site {s:?}: expected NAME@BODY=x,y,z"))?;
    let (body, xyz) = rest
        .split_once('=')
        .ok_or_else(|| format!("site {s:?}: expected NAME@BODY=x,y,z"))?;
    let v: Vec<f64> = xyz
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|e| format!("site {s:?}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    let pos: [f64; 3] = v
        .try_into()
        .map_err(|_| format!("site {s:?}: need three coordinates"))?;
    Ok(SiteDesc {
        name: name.into(),
        body: body.into(),
        pos,
        quat: [1.0, 0.0, 0.0, 0.0],
    })
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let mut urdf: Option<PathBuf> = None;
    let mut out: Option<PathBuf> = None;
    let mut sites = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--g1-sites" => sites.extend(g1_extra_sites()),
            "--site" => sites.push(parse_site(&args.next().ok_or("--site needs a value")?)?),
            "-o" | "--out" => out = Some(args.next().ok_or("-o needs a path")?.into()),
            "-h" | "--help" => {
                println!("usage: urdf_to_description URDF [--g1-sites] [--site NAME@BODY=x,y,z]... [-o OUT]");
                return Ok(());
            }
            _ if urdf.is_none() => urdf = Some(a.into()),
            _ => return Err(format!("unexpected argument {a:?}")),
        }
    }
    let urdf = urdf.ok_or("missing URDF path (see --help)")?;
    let d = Description::from_urdf_file(&urdf, &sites).map_err(|e| e.to_string())?;
    let text = d.to_toml().map_err(|e| e.to_string())?;
    match out {
        Some(p) => std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("urdf_to_description: {e}");
            ExitCode::FAILURE
        }
    }
}
