//! How results are printed: one JSON object on a line with `--json`, pretty-printed JSON otherwise (for the
//! commands without a table of their own).

use serde::Serialize;

pub fn print<T: Serialize>(v: &T, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(v)?);
    } else {
        println!("{}", serde_json::to_string_pretty(v)?);
    }
    Ok(())
}

/// The `kino` binary itself, which the demo, eval and the benchmarks start as a subprocess.
pub fn kino_exe() -> anyhow::Result<std::path::PathBuf> {
    Ok(std::env::current_exe()?)
}
