//! A root's files are owner-only while it runs and gone once its last node has gone; a root whose process was
//! killed is swept by `remove_root`.

use std::os::unix::fs::PermissionsExt;

use ipc_schemas::{source, Goal, RobotState, Topic};
use kino_bus::{remove_root, root_files, Bus};

fn root(tag: &str) -> String {
    format!("t-bus-clean-{tag}-{}", std::process::id())
}

#[test]
fn a_running_root_is_owner_only_and_leaves_no_file_once_its_last_node_is_gone() {
    let r = root("drop");
    {
        let a = Bus::new(&r, "a", source::TEST).unwrap();
        let b = Bus::new(&r, "b", source::TEST).unwrap();
        let mut p = a.publisher::<RobotState>().unwrap();
        let mut s = b.subscriber::<RobotState>().unwrap();
        let board = a.blackboard::<Goal>().unwrap();
        let _w = board.publisher(&a, source::TEST).unwrap();
        let _server = a
            .server::<ipc_schemas::PathRequest, ipc_schemas::PathResponse>(Topic::Path)
            .unwrap();
        p.publish(&RobotState::default()).unwrap();
        assert!(s.poll());
        let files = root_files(&r);
        assert!(
            files.iter().any(|f| f.starts_with("/dev/shm")),
            "segments in /dev/shm: {files:?}"
        );
        for f in files.iter().filter(|f| f.is_file()) {
            let mode = std::fs::metadata(f).unwrap().permissions().mode();
            assert_eq!(
                mode & 0o077,
                0,
                "{} is {:o}: not owner-only",
                f.display(),
                mode
            );
        }
        drop(a);
        // One node is still alive: nothing of the root may go.
        assert!(remove_root(&r).is_none());
        assert!(!root_files(&r).is_empty());
    }
    let left = root_files(&r);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn removing_a_root_nobody_uses_is_harmless() {
    let r = root("none");
    assert_eq!(remove_root(&r).map(|x| x.files), Some(0));
}

#[test]
fn a_tap_that_is_the_last_node_of_its_root_removes_the_root_when_dropped() {
    // The tap holds its bus beside its subscribers; the root goes only if the bus drops after them.
    let r = root("tap");
    let rr = r.clone();
    // Ten subscribers are opened on the stack: a large stack, as the recorder gives its tap thread.
    std::thread::Builder::new()
        .stack_size(16 << 20)
        .spawn(move || {
            let tap = kino_bus::tap::Tap::open(&rr, "tap").unwrap();
            assert!(!root_files(&rr).is_empty());
            drop(tap);
        })
        .unwrap()
        .join()
        .unwrap();
    let left = root_files(&r);
    assert!(left.is_empty(), "left behind: {left:?}");
}
