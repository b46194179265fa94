//! `kino fault-helper MODE`: one misbehaving bus neighbour (`kino_benchmarks::fault`), run by the isolation
//! benchmark, the bus walk and the supervisor tests.

use kino_benchmarks::fault::{run_helper, FaultMode};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub root: String,
    /// churn: open readers of the loop's services and a planner-record publisher; flood: publish planner records
    /// as fast as possible; hog: burn a CPU.
    #[arg(value_enum)]
    pub mode: FaultMode,
    #[arg(long)]
    pub cpu: Option<usize>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    run_helper(a.mode, &a.root, a.cpu)
}
