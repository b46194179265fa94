//! A process killed with SIGKILL leaves its iceoryx2 files; removing its finished root takes every one of them
//! away, and nothing of a root is ever accessible to other users.

use std::io::BufRead;
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};

use kino_bus::{remove_root, root_files};
use kino_launch::child::unique_root;
use rt_tests::bin;

#[test]
fn a_killed_process_leaves_files_that_removing_its_root_takes_away() {
    let (ra, rb) = (unique_root("hyg-a"), unique_root("hyg-b"));
    let mut child = Command::new(bin("schema_echo"))
        .args([&ra, &rb, "20"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready");
    for r in [&ra, &rb] {
        let files = root_files(r);
        assert!(!files.is_empty(), "the echo process created {r}'s files");
        for f in files.iter().filter(|f| f.is_file()) {
            let mode = std::fs::metadata(f).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{} is {:o}", f.display(), mode);
        }
        // While its node lives, the root stays.
        assert!(remove_root(r).is_none());
    }
    child.kill().unwrap();
    child.wait().unwrap();
    for r in [&ra, &rb] {
        assert!(!root_files(r).is_empty(), "SIGKILL leaves {r}'s files");
        let removed = remove_root(r).expect("no node of a killed process's root is alive");
        assert!(removed.dead_nodes >= 1, "{removed:?}");
        let left = root_files(r);
        assert!(left.is_empty(), "left behind: {left:?}");
    }
}
