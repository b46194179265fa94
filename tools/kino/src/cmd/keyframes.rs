//! kino keyframes extract|check, kino bench keyframes.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Subcommand)]
pub enum KeyframesCmd { Check }
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn run(_: KeyframesCmd) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
