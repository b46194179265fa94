//! kino up (supervisor) and the core benchmarks: loop, ipc, isolation.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Args)]
pub struct Args {}
#[derive(clap::Args)]
pub struct BenchLoopArgs {}
#[derive(clap::Args)]
pub struct BenchIpcArgs {}
#[derive(clap::Args)]
pub struct BenchIsolationArgs {}
pub fn run(_: Args) -> anyhow::Result<()> { bail!("kino up is not built yet") }
pub fn bench_loop(_: BenchLoopArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench_ipc(_: BenchIpcArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench_isolation(_: BenchIsolationArgs) -> anyhow::Result<()> { bail!("not built yet") }
