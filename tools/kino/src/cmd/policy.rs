//! `kino policy check|run`: thin wrappers over `kino_policy`.
use std::path::PathBuf;

use anyhow::{bail, Context};
use kino_policy::runner::{read_csv, run_policy_rows, write_csv, RawRunner};
use kino_policy::{CompileOptions, LoadOptions, Policy, WeightPrecision};

#[derive(clap::Subcommand)]
pub enum PolicyCmd {
    /// Print the contract a policy file declares, its joint mapping and compiled shape (or the precise error).
    Check(CheckArgs),
    /// Feed one observation row per policy step (recurrent state carried) and write the raw outputs.
    Run(RunArgs),
}

#[derive(clap::Args)]
pub struct CheckArgs {
    /// ONNX file (contract from its sidecar JSON or metadata_props).
    pub file: PathBuf,
    /// Contract JSON to use instead of the sidecar / metadata_props.
    #[arg(long)]
    pub contract: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct RunArgs {
    #[arg(long)]
    pub weights: PathBuf,
    /// Contract JSON to use instead of the sidecar / metadata_props.
    #[arg(long)]
    pub contract: Option<PathBuf>,
    #[arg(long)]
    pub obs_csv: PathBuf,
    #[arg(long)]
    pub out_csv: PathBuf,
    /// Evaluate an ONNX file without metadata: rows hold the non-recurrent inputs in graph order; `X_in` is fed
    /// from `X_out` of the previous step.
    #[arg(long)]
    pub raw: bool,
    /// Weight storage (overrides the contract's weight_precision): f32, f16, bf16.
    #[arg(long)]
    pub precision: Option<String>,
}

fn precision(p: &Option<String>) -> anyhow::Result<Option<WeightPrecision>> {
    match p {
        None => Ok(None),
        Some(s) => Ok(Some(WeightPrecision::parse(s).with_context(|| {
            format!("--precision {s}: expected f32, f16 or bf16")
        })?)),
    }
}

fn load(file: &PathBuf, contract: &Option<PathBuf>, opts: LoadOptions) -> anyhow::Result<Policy> {
    let p = match contract {
        Some(c) => Policy::load_with_contract(file, c, opts),
        None => Policy::load_with(file, opts),
    };
    p.with_context(|| format!("policy {}", file.display()))
}

fn check(a: CheckArgs) -> anyhow::Result<()> {
    let p = load(&a.file, &a.contract, LoadOptions::default())?;
    let c = p.contract();
    println!("policy     {}", a.file.display());
    println!(
        "contract   {} ({})",
        if c.name.is_empty() {
            "<unnamed>"
        } else {
            &c.name
        },
        c.source
    );
    if c.untrained {
        println!("           UNTRAINED test policy (random weights)");
    }
    println!(
        "timing     policy_dt {} s = {} ticks of the 500 Hz loop",
        c.policy_dt, c.decimation
    );
    println!(
        "io         observation '{}' [{}], action '{}' [{}]",
        c.obs_input,
        c.obs_dim(),
        c.action_output,
        c.num_joints()
    );
    for (i, o) in &c.recurrent {
        println!("recurrent  {i} <- {o}");
    }
    println!("precision  {}", p.precision().name());
    println!("observation terms ({} floats):", c.obs_dim());
    for t in &c.terms {
        let scale = if t.scale.iter().all(|&s| s == t.scale[0]) {
            format!("{}", t.scale[0])
        } else {
            format!("{:?}", t.scale)
        };
        let clip = t
            .clip
            .map(|(l, h)| format!(", clip [{l}, {h}]"))
            .unwrap_or_default();
        println!(
            "  {:<20} dim {:>2} x history {:>2}, scale {scale}{clip}",
            t.kind.name(),
            t.dim,
            t.history
        );
    }
    println!("joints (policy index -> SDK index: name, default, kp, kd, action scale):");
    for (i, n) in c.joint_names.iter().enumerate() {
        println!(
            "  {i:>2} -> {:>2}  {n:<28} {:>7.3} {:>8.3} {:>6.3} {:>6.4}",
            c.joint_sdk[i], c.default_q[i], c.kp[i], c.kd[i], c.action_scale[i]
        );
    }
    if !c.held.is_empty() {
        println!("held joints (SDK index: name, q, kp, kd):");
        for h in &c.held {
            println!(
                "  {:>2}  {:<28} {:>6.3} {:>7.2} {:>5.2}",
                h.sdk,
                kino_robot::JOINTS[h.sdk].name,
                h.q,
                h.kp,
                h.kd
            );
        }
    }
    let s = p.executor().summary();
    println!(
        "compiled   {} steps, {} nodes folded, {} weight bytes, {} MACs, kernels {}",
        s.steps.len(),
        s.folded_nodes,
        s.weight_bytes,
        s.macs,
        s.isa
    );
    for l in &s.steps {
        println!("  {l}");
    }
    for d in &s.bound_dims {
        println!("  bound dimension: {d}");
    }
    Ok(())
}

fn run_cmd(a: RunArgs) -> anyhow::Result<()> {
    let prec = precision(&a.precision)?;
    let (_, rows) = read_csv(&a.obs_csv)?;
    let (header, out) = if a.raw {
        if a.contract.is_some() {
            bail!("--raw evaluates a file without metadata; --contract does not apply");
        }
        let mut opts = CompileOptions::default();
        if let Some(p) = prec {
            opts.precision = p;
        }
        let mut r = RawRunner::load(&a.weights, opts)
            .with_context(|| format!("model {}", a.weights.display()))?;
        let out = r.run_rows(&rows)?;
        (r.header(), out)
    } else {
        let mut p = load(
            &a.weights,
            &a.contract,
            LoadOptions {
                precision: prec,
                isa: None,
            },
        )?;
        run_policy_rows(&mut p, &rows)?
    };
    write_csv(&a.out_csv, &header, &out)?;
    eprintln!("{} steps -> {}", out.len(), a.out_csv.display());
    Ok(())
}

pub fn run(c: PolicyCmd) -> anyhow::Result<()> {
    match c {
        PolicyCmd::Check(a) => check(a),
        PolicyCmd::Run(a) => run_cmd(a),
    }
}
