//! kino bench bridge: LowState → LowCmd through the G1 bridge.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
