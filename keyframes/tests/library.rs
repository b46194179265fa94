//! The shipped G1 library passes its check and keeps its published names; broken libraries fail with the
//! expected file:line messages; provenance is verifiable.
mod common;

use common::*;
use kino_keyframes::bodies::G1Kinematics;
use kino_keyframes::clip::{self, LoadOptions};
use kino_keyframes::library::{Hand, Library, LibraryError, Provenance, Task};
use kino_robot::Model;

#[test]
fn the_shipped_library_passes_check_from_the_embedded_copy_and_from_the_files() {
    let lib = Library::embedded_g1();
    let issues = lib.check();
    assert!(
        issues.is_empty(),
        "{}",
        issues
            .iter()
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join("\n")
    );
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/g1");
    let files = Library::load(dir).unwrap();
    assert_eq!(files.entries.len(), lib.entries.len());
    assert_eq!(
        files.names().collect::<Vec<_>>(),
        lib.names().collect::<Vec<_>>()
    );
}

#[test]
fn the_published_names_and_stage_order_are_present() {
    let lib = Library::embedded_g1();
    let box_order = [
        "stand",
        "approach_box",
        "crouch_to_pick_box",
        "lift_box",
        "carry_box",
        "crouch_to_place_box",
        "release_box",
    ];
    let bucket_order = [
        "stand",
        "approach_bucket",
        "reach_bucket_right_hand",
        "lift_bucket",
        "carry_bucket",
        "place_bucket",
        "release_bucket",
    ];
    for n in box_order
        .iter()
        .chain(&bucket_order)
        .chain(&["walk_to_location"])
    {
        assert!(lib.get(n).is_some(), "missing {n}");
    }
    // The README lists every name.
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/g1/README.md")).unwrap();
    for n in lib.names() {
        assert!(
            readme.contains(&format!("`{n}`")),
            "README does not list {n}"
        );
    }
    for n in &box_order[1..] {
        assert_eq!(lib.get(n).unwrap().task, Task::Box);
    }
    assert_eq!(
        lib.get("carry_box").unwrap().hands,
        vec![Hand::Left, Hand::Right]
    );
    assert_eq!(lib.get("carry_bucket").unwrap().hands, vec![Hand::Right]);
    assert!(!lib.get("release_bucket").unwrap().object_held);
    assert!(lib.for_task(Task::Bucket).all(|k| k.task != Task::Box));
}

#[test]
fn box_keyframes_are_the_clip_frames_they_cite() {
    let lib = Library::embedded_g1();
    let c = clip::load(
        motion("g1_omomo_sub3_largebox_003_w_obj.npz"),
        &LoadOptions::default(),
    )
    .unwrap();
    let obj = c.object.as_ref().unwrap();
    let mut n = 0;
    for k in lib.entries.iter().filter(|k| k.task == Task::Box) {
        let Provenance::Clip { clip, frame } = &k.provenance else {
            panic!("{} is not from the clip", k.name)
        };
        assert_eq!(clip, "g1_omomo_sub3_largebox_003_w_obj.npz");
        let d = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        // 6 decimals in the file.
        assert!(d(&k.pose.q, &c.q[*frame]) < 1e-6, "{}", k.name);
        assert!(
            d(&k.pose.root_pos, &c.root_pos[*frame]) < 1e-6,
            "{}",
            k.name
        );
        assert!(
            d(&k.pose.root_quat, &c.root_quat[*frame]) < 1e-6,
            "{}",
            k.name
        );
        let o = k.object.as_ref().unwrap();
        assert!(d(&o.pos, &obj.pos[*frame]) < 1e-6, "{}", k.name);
        n += 1;
    }
    assert_eq!(n, 6);
    // Stage order follows the clip.
    let frame = |name: &str| match &lib.get(name).unwrap().provenance {
        Provenance::Clip { frame, .. } => *frame,
        _ => unreachable!(),
    };
    let order = [
        "approach_box",
        "crouch_to_pick_box",
        "lift_box",
        "carry_box",
        "crouch_to_place_box",
        "release_box",
    ];
    assert!(
        order.windows(2).all(|w| frame(w[0]) < frame(w[1])),
        "{:?}",
        order.map(frame)
    );
}

/// Parse "<frame> at [x, y, z] tol T".
fn parse_at(c: &str) -> Option<(String, [f64; 3], f64)> {
    let (name, rest) = c.split_once(" at [")?;
    let (xyz, tol) = rest.split_once("] tol ")?;
    let v: Vec<f64> = xyz
        .split(',')
        .map(|s| s.trim().parse().ok())
        .collect::<Option<_>>()?;
    Some((
        name.to_string(),
        [v[0], v[1], v[2]],
        tol.trim().parse().ok()?,
    ))
}

#[test]
fn ik_authored_keyframes_meet_their_stated_position_constraints_by_fk() {
    let lib = Library::embedded_g1();
    let model = Model::g1();
    let mut fk = G1Kinematics::from_model(model.clone());
    let mut checked = 0;
    for k in &lib.entries {
        let Provenance::Ik { constraints } = &k.provenance else {
            continue;
        };
        for c in constraints {
            let Some((frame, target, tol)) = parse_at(c) else {
                continue;
            };
            let f = model.frame(&frame).unwrap();
            let p = fk.frame_position(f, k.pose.root_pos, k.pose.root_quat, &k.pose.q);
            let err = ((p[0] - target[0]).powi(2)
                + (p[1] - target[1]).powi(2)
                + (p[2] - target[2]).powi(2))
            .sqrt();
            assert!(err <= tol + 1e-6, "{}: {c}: error {err:.4}", k.name);
            checked += 1;
        }
    }
    assert!(checked >= 15, "only {checked} constraints checked");
}

const BROKEN: &str = r#"
[[keyframe]]
name = "stand"
description = "fine"
task = "any"
tags = ["stand"]
object_held = false

[keyframe.pose]
root_pos = [0.0, 0.0, 0.76]
root_quat = [1.0, 0.0, 0.0, 0.0]
q = [-0.312, 0, 0, 0.669, -0.363, 0, -0.312, 0, 0, 0.669, -0.363, 0, 0, 0, 0, 0.2, 0.2, 0, 0.6, 0, 0, 0, 0.2, -0.2, 0, 0.6, 0, 0, 0]

[keyframe.provenance]
source = "joint_space"
constraints = ["default pose"]

[[keyframe]]
name = "stand"
description = "   "
task = "box"
tags = ["flying"]
object_held = true
hands = []

[keyframe.pose]
root_pos = [0.0, 0.0, 0.30]
root_quat = [0.9, 0.0, 0.0, 0.0]
q = [-0.312, 0, 0, 3.5, -0.363, 0, -0.312, 0, 0, 0.669, -0.363, 0, 0, 0, 0, 0.2, 0.2, 0, 0.6, 0, 0, 0, 0.2, -0.2, 0, 0.6, 0, 0, 0]

[keyframe.provenance]
source = "clip"
clip = "x.npz"
frame = 3

[[keyframe]]
name = "Hold Box"
description = "holds a box far away"
task = "box"
tags = ["carry"]
object_held = true
hands = ["left"]

[keyframe.pose]
root_pos = [0.0, 0.0, 0.76]
root_quat = [1.0, 0.0, 0.0, 0.0]
q = [-0.312, 0, 0, 0.669, -0.363, 0, -0.312, 0, 0, 0.669, -0.363, 0, 0, 0, 0, 0.2, 0.2, 0, 0.6, 0, 0, 0, 0.2, -0.2, 0, 0.6, 0, 0, 0]

[keyframe.object]
pos = [3.0, 0.0, 0.2]
quat = [1.0, 0.0, 0.0, 0.0]
half_extents = [0.2, 0.2, -0.1]

[keyframe.provenance]
source = "ik"
constraints = []
"#;

#[test]
fn a_deliberately_broken_library_fails_with_the_expected_messages() {
    let dir = temp_dir("broken_lib");
    let p = dir.join("broken.toml");
    std::fs::write(&p, BROKEN).unwrap();
    let err = Library::load(&p).unwrap_err();
    let LibraryError::Invalid { issues } = &err else {
        panic!("{err}")
    };
    let file = p.display().to_string();
    let has = |line: usize, text: &str| {
        issues
            .iter()
            .any(|i| i.file == file && i.line == line && i.message.contains(text))
    };
    let all = issues
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(has(19, "duplicate name (first defined at"), "{all}");
    assert!(has(20, "description is empty"), "{all}");
    assert!(has(22, "unknown tag \"flying\""), "{all}");
    assert!(has(24, "object_held = true but no hands listed"), "{all}");
    assert!(has(28, "root_quat norm 0.900000 is not 1"), "{all}");
    assert!(has(29, "q[3] left_knee_joint = 3.5 outside"), "{all}");
    assert!(has(27, "sole is"), "{all}");
    assert!(has(24, "no [keyframe.object] frame"), "{all}");
    assert!(has(37, "name must be snake_case"), "{all}");
    // The object table's span starts at its header or first key.
    assert!(
        (49..=50).any(|l| has(l, "half_extents [0.2, 0.2, -0.1] must be > 0")),
        "{all}"
    );
    assert!(has(42, "Left palm is"), "{all}");
    // The error text names file and line.
    let text = err.to_string();
    assert!(text.contains(&format!("{file}:20:")), "{text}");
}

#[test]
fn parse_errors_name_the_file_and_line() {
    let text = BROKEN.replacen("object_held = false", "object_held = \"no\"", 1);
    let err = Library::parse_files([("lib.toml", text.as_str())]).unwrap_err();
    let LibraryError::Parse { file, line, .. } = &err else {
        panic!("{err}")
    };
    assert_eq!((file.as_str(), *line), ("lib.toml", 7), "{err}");
    let short = BROKEN.replacen("q = [-0.312, 0, 0, 0.669", "q = [0.669", 1);
    let err = Library::parse_files([("lib.toml", short.as_str())])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("lib.toml:12:") && err.contains("q has 26 values, expected 29"),
        "{err}"
    );
    let unknown = BROKEN.replacen(
        "object_held = false",
        "object_held = false\ncolour = \"red\"",
        1,
    );
    let err = Library::parse_files([("lib.toml", unknown.as_str())])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("lib.toml:8:") && err.contains("colour"),
        "{err}"
    );
}
