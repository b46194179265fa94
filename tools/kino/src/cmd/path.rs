//! kino path plan|plot, kino bench path.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Subcommand)]
pub enum PathCmd { Plan }
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn run(_: PathCmd) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
