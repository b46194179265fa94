//! kino demo, kino eval, kino bench planner.
//! (Placeholder while the area is being built: every entry point refuses with a clear message.)
use anyhow::bail;

#[derive(clap::Args)]
pub struct DemoArgs {}
#[derive(clap::Args)]
pub struct EvalArgs {}
#[derive(clap::Args)]
pub struct BenchPlannerArgs {}
pub fn run_demo(_: DemoArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn run_eval(_: EvalArgs) -> anyhow::Result<()> { bail!("not built yet") }
pub fn bench_planner(_: BenchPlannerArgs) -> anyhow::Result<()> { bail!("not built yet") }
