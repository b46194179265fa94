//! kino retarget, kino bench retarget.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Args)]
pub struct Args {}
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn run(_: Args) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
