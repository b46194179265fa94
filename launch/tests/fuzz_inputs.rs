//! Launch files with any damage: the shipped ones (tools/launch/*.toml) edited by `kino_rt::fuzz` (truncated,
//! bytes flipped, set, inserted or removed, crossed over), or arbitrary bytes. `Plan::load` never panics, and what it refuses names the
//! file (and, from the TOML parser, the line and column of the fault).

use std::path::{Path, PathBuf};

use kino_launch::spec::{Plan, PlanError};
use kino_rt::fuzz::input;
use proptest::prelude::*;

fn seeds() -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/launch");
    let mut v: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("kino-launch-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_shipped_launch_files_are_the_seed_corpus_and_parse() {
    let s = seeds();
    assert!(s.len() >= 2, "{s:?}");
    for (name, bytes) in &s {
        let text = std::str::from_utf8(bytes).unwrap();
        toml::from_str::<kino_launch::LaunchFile>(text).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn a_truncated_or_corrupted_launch_file_is_refused_naming_the_file(
        bytes in input(seeds().into_iter().map(|s| s.1).collect(), 512), case in any::<u64>(),
    ) {
        let name = format!("case-{case}.toml");
        let path = scratch().join(&name);
        std::fs::write(&path, &bytes).unwrap();
        match Plan::load(&path) {
            Ok(_) => {}
            Err(e) => {
                let msg = e.to_string();
                let p = path.display().to_string();
                prop_assert!(msg.contains(&p), "error does not name {p}: {msg}");
                if let PlanError::Parse { .. } = e {
                    // The TOML parser's message carries the line and column.
                    prop_assert!(msg.contains("line") || msg.contains("UTF-8") || msg.contains("utf-8"), "{msg}");
                }
            }
        }
    }
}
