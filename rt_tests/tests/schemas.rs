//! Every message type crosses real shared memory between two processes intact; layouts are pinned so a change
//! without a schema-version bump fails here; a binary built against another layout is refused with a clear error.

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;
use ipc_schemas::*;
use kino_bus::{Bus, BusError};
use rt_tests::{bin, unique_root, wait_until};

#[test]
fn message_layouts_match_the_pinned_sizes_of_schema_version_2() {
    assert_eq!(
        SCHEMA_VERSION, 2,
        "bump the pinned sizes together with the schema version"
    );
    let sizes = [
        ("Header", core::mem::size_of::<Header>(), 24),
        ("RobotState", core::mem::size_of::<RobotState>(), 520),
        // v2: ObjectState gained `source` (in the old padding byte) and `age_ms`.
        ("ObjectState", core::mem::size_of::<ObjectState>(), 80),
        ("JointCommand", core::mem::size_of::<JointCommand>(), 632),
        ("Goal", core::mem::size_of::<Goal>(), 224),
        ("ControlStatus", core::mem::size_of::<ControlStatus>(), 128),
        ("CameraFrame", core::mem::size_of::<CameraFrame>(), 921_640),
        ("PlannerLog", core::mem::size_of::<PlannerLog>(), 4128),
        (
            "SafetyOverride",
            core::mem::size_of::<SafetyOverride>(),
            160,
        ),
        ("VlmRequest", core::mem::size_of::<VlmRequest>(), 5168),
        ("VlmReply", core::mem::size_of::<VlmReply>(), 400),
        (
            "RetargetRequest",
            core::mem::size_of::<RetargetRequest>(),
            328,
        ),
        (
            "RetargetResponse",
            core::mem::size_of::<RetargetResponse>(),
            504,
        ),
        ("PathRequest", core::mem::size_of::<PathRequest>(), 72),
        ("PathResponse", core::mem::size_of::<PathResponse>(), 712),
    ];
    let mut wrong = Vec::new();
    for (name, got, want) in sizes {
        if got != want {
            wrong.push(format!("{name}: {got} (pinned {want})"));
        }
    }
    assert!(wrong.is_empty(), "layouts changed: {wrong:?}");
    assert_eq!(core::mem::align_of::<RobotState>(), 8);
    assert_eq!(core::mem::align_of::<JointCommand>(), 8);
}

fn filled<T: Copy>(seed: u8) -> T {
    // A distinctive, fully initialised bit pattern; every type here is plain data of f32/u32/u8 fields, and the
    // pattern 0x3f repeated is the finite f32 0.74…
    let mut v = core::mem::MaybeUninit::<T>::uninit();
    // SAFETY: writes size_of::<T>() bytes into the uninitialised value; all-bytes patterns are valid for these
    // plain-data message types (integers, floats, byte arrays).
    unsafe {
        core::ptr::write_bytes(
            v.as_mut_ptr() as *mut u8,
            0x3f ^ seed,
            core::mem::size_of::<T>(),
        );
        v.assume_init()
    }
}

fn bytes_after_header<T>(v: &T) -> &[u8] {
    // SAFETY: reads the bytes of a plain-data value we own, after its 24-byte header.
    unsafe {
        core::slice::from_raw_parts(
            (v as *const T as *const u8).add(24),
            core::mem::size_of::<T>() - 24,
        )
    }
}

fn roundtrip<T: Message>(a: &Bus, b: &Bus, seed: u8) {
    let mut publ = a.publisher::<T>().unwrap();
    let mut sub = b.subscriber::<T>().unwrap();
    let msg: T = filled(seed);
    let got = wait_until(Duration::from_secs(10), || {
        publ.publish(&msg).unwrap();
        std::thread::sleep(Duration::from_millis(2));
        sub.next().unwrap()
    })
    .unwrap_or_else(|| panic!("{} did not come back", core::any::type_name::<T>()));
    assert_eq!(
        bytes_after_header(&got),
        bytes_after_header(&msg),
        "{} changed on its way through shared memory",
        core::any::type_name::<T>()
    );
    assert_eq!(got.header().source, source::TEST);
}

#[test]
fn every_message_type_round_trips_through_shared_memory_between_two_processes() {
    // Camera frames are 0.9 MB values: give the copies a stack that holds them.
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(roundtrip_all)
        .unwrap()
        .join()
        .unwrap();
}

fn roundtrip_all() {
    let (ra, rb) = (unique_root("schema-a"), unique_root("schema-b"));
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
    let a = Bus::new(&ra, "test-a", source::TEST).unwrap();
    let b = Bus::new(&rb, "test-b", source::TEST).unwrap();
    roundtrip::<RobotState>(&a, &b, 1);
    roundtrip::<ObjectState>(&a, &b, 2);
    roundtrip::<JointCommand>(&a, &b, 3);
    roundtrip::<Goal>(&a, &b, 4);
    roundtrip::<ControlStatus>(&a, &b, 5);
    roundtrip::<CameraFrame>(&a, &b, 6);
    roundtrip::<PlannerLog>(&a, &b, 7);
    roundtrip::<SafetyOverride>(&a, &b, 8);
    roundtrip::<VlmRequest>(&a, &b, 9);
    roundtrip::<VlmReply>(&a, &b, 10);

    let client = a
        .client::<RetargetRequest, RetargetResponse>(Topic::Retarget)
        .unwrap();
    let mut req: RetargetRequest = filled(11);
    req.request_id = 4242;
    let resp = client.call(&req, Duration::from_secs(5)).unwrap();
    assert_eq!(resp.request_id, 4242);
    assert_eq!(resp.keyframe, req.keyframe);
    let client = a.client::<PathRequest, PathResponse>(Topic::Path).unwrap();
    let mut req: PathRequest = filled(12);
    req.request_id = 77;
    let resp = client.call(&req, Duration::from_secs(5)).unwrap();
    assert_eq!(
        (resp.request_id, resp.num_goals, resp.goals[0]),
        (77, 1, req.goal)
    );
    let _ = child.kill();
    let _ = child.wait();
}

/// A payload type with the same topic but another layout: what a binary built against another schema sends.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("kino::RobotState::v0")]
#[repr(C)]
struct OldRobotState {
    header: Header,
    q: [f32; 12],
}

impl Message for OldRobotState {
    const TOPIC: Topic = Topic::RobotState;
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

#[test]
fn a_binary_built_against_another_layout_is_refused_naming_the_service() {
    let root = unique_root("schema-mismatch");
    let bus = Bus::new(&root, "new", source::TEST).unwrap();
    let _current = bus.publisher::<RobotState>().unwrap();
    let err = bus
        .subscriber::<OldRobotState>()
        .err()
        .expect("an incompatible layout must be refused");
    assert!(matches!(err, BusError::IncompatibleTypes { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains(&format!("kino/{root}/v{SCHEMA_VERSION}/robot_state")),
        "{msg}"
    );
}

#[test]
fn services_of_different_roots_never_see_each_other() {
    let (r1, r2) = (unique_root("iso-1"), unique_root("iso-2"));
    let b1 = Bus::new(&r1, "one", source::TEST).unwrap();
    let b2 = Bus::new(&r2, "two", source::TEST).unwrap();
    let mut p = b1.publisher::<Goal>().unwrap();
    let mut s = b2.subscriber::<Goal>().unwrap();
    p.publish(&Goal {
        goal_id: 5,
        ..Default::default()
    })
    .unwrap();
    std::thread::sleep(Duration::from_millis(20));
    assert!(!s.poll());
}
