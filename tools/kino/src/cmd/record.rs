//! kino inspect, kino replay, kino plot, kino bench recorder.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Args)]
pub struct InspectArgs {}
#[derive(clap::Args)]
pub struct ReplayArgs {}
#[derive(clap::Args)]
pub struct PlotArgs {}
#[derive(clap::Args)]
pub struct BenchArgs {}
pub fn inspect(_: InspectArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn replay(_: ReplayArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn plot(_: PlotArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench(_: BenchArgs) -> anyhow::Result<()> { bail!("not built yet") }
