//! The benchmark behind `kino bench policy --json`, runnable without building the whole CLI:
//! `cargo run --release -p kino_policy --example bench_policy [iters] [cpu]`.
use kino_policy::bench::{run, BenchConfig};
use kino_policy::reference::workspace_root;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let iters = args.next().map(|s| s.parse()).transpose()?.unwrap_or(5000);
    let cpu = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    let shared = std::env::var_os("KINO_SHARED")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared"));
    let cfg = BenchConfig {
        walking_onnx: shared.join("policies/g1_locomotion/g1_motion_lstm.onnx"),
        walking_contract: workspace_root().join("weights/unitree_g1_walking.json"),
        cache_dir: kino_policy::testpolicy::cache_dir(),
        iters,
        warmup: iters / 10,
        cpu: Some(cpu),
    };
    println!("{}", serde_json::to_string(&run(&cfg)?)?);
    Ok(())
}
