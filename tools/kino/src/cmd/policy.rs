//! kino policy check|run, kino bench policy.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Subcommand)]
pub enum PolicyCmd { Check }
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn run(_: PolicyCmd) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
