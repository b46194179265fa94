//! The recorder benchmark without the whole `kino` CLI: `cargo run --release -p kino_recorder --example
//! bench_recorder -- [multiplier] [seconds]` prints the same JSON as `kino bench recorder --json`.
fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let multiplier: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(10.0);
    let seconds: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(5.0);
    let cfg = kino_recorder::bench::BenchConfig::new(
        multiplier,
        std::time::Duration::from_secs_f64(seconds),
    );
    let r = kino_recorder::bench::run(&cfg)?;
    println!("{}", serde_json::to_string(&r)?);
    Ok(())
}
