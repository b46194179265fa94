//! The `kino bench path --json` measurement without building the whole CLI:
//! `cargo run --release -p kino_path_planner --example bench_path [pairs]`.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = kino_path_planner::bench::BenchConfig::default();
    if let Some(n) = std::env::args().nth(1) {
        cfg.pairs = n.parse()?;
    }
    let report = kino_path_planner::bench::run(&cfg)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
