//! `kino`: the one command-line entry point of KINO-RT. A thin CLI: [`cli`] holds the clap definitions, each
//! module under `cmd/` parses, calls the library (`kino_launch`, `kino_benchmarks` and the area crates) and
//! prints.

use clap::Parser;

// Counts allocations of threads that arm it (the benchmarks prove real-time code allocates nothing); unarmed
// threads pay one thread-local read.
#[global_allocator]
static ALLOC: kino_rt::CountingAlloc = kino_rt::CountingAlloc;

mod cli;
mod cmd;
mod output;

use cli::{Cli, Command};

fn main() -> anyhow::Result<()> {
    let Cli { json, command } = Cli::parse();
    match command {
        Command::Up(a) => cmd::up::run(a),
        Command::Demo(a) => cmd::demo::run(a, json),
        Command::Eval(a) => cmd::eval::run(a, json),
        Command::Chaos(a) => cmd::chaos::run(a, json),
        Command::Bench(b) => cmd::bench::run(b, json),
        Command::Policy(c) => cmd::policy::run(c),
        Command::Rt(c) => cmd::rt::run(c, json),
        Command::Sim(c) => cmd::sim::run(c, json),
        Command::Retarget(a) => cmd::retarget::run(a, json),
        Command::Path(c) => cmd::path::run(c, json),
        Command::Keyframes(c) => cmd::keyframes::run(c, json),
        Command::Inspect(a) => cmd::record::inspect(a, json),
        Command::Replay(a) => cmd::record::replay(a, json),
        Command::Plot(a) => cmd::record::plot(a),
        Command::FaultHelper(a) => cmd::fault::run(a),
    }
}
