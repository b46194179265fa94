//! kino sim walk, kino bench sim.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Subcommand)]
pub enum SimCmd { Walk }
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn run(_: SimCmd) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
