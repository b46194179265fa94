//! Fuzzing of the keyframe library and motion-clip loaders (every outside input must be refused, never panic).
//!
//! Each property starts from a seed corpus kept in the repository (the shipped `g1/*.toml` library files and the
//! small clips under `tests/corpus/`), mutates it (truncation, byte flips, insertions, splices between seeds) or
//! replaces it with arbitrary bytes, loads the result from a file and checks: `Ok`, or an error that names the
//! file and where in it (line, frame or column) the parser stopped.
use std::path::{Path, PathBuf};

use kino_keyframes::clip::{self, ClipError, LoadOptions, Position};
use kino_keyframes::library::{Library, LibraryError};
use kino_rt::fuzz::{config, input};
use proptest::prelude::*;

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(manifest(rel)).unwrap_or_else(|e| panic!("seed {rel}: {e}"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz_inputs");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn library_seeds() -> Vec<Vec<u8>> {
    ["g1/box.toml", "g1/bucket.toml", "g1/locomotion.toml"]
        .map(read)
        .to_vec()
}

fn csv_seeds() -> Vec<Vec<u8>> {
    [
        "tests/corpus/clip_with_object.csv",
        "tests/corpus/clip_lafan.csv",
    ]
    .map(read)
    .to_vec()
}

fn npz_seeds() -> Vec<Vec<u8>> {
    [
        "tests/corpus/clip_holosoma.npz",
        "tests/corpus/clip_beyondmimic.npz",
    ]
    .map(read)
    .to_vec()
}

/// The clip error names the file and where in it the loader stopped.
fn assert_clip_error_names_file_and_place(e: &ClipError, path: &Path) {
    let msg = e.to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    if let ClipError::Invalid { at, column, .. } = e {
        assert!(!column.is_empty(), "{msg}");
        match at {
            Position::Line(l) => assert!(*l >= 1 && msg.contains(&format!("line {l}")), "{msg}"),
            Position::Frame(f) => assert!(msg.contains(&format!("frame {f}")), "{msg}"),
            Position::File => {}
        }
    }
}

#[test]
fn the_seed_corpus_loads() {
    for f in ["g1/box.toml", "g1/bucket.toml", "g1/locomotion.toml"] {
        Library::load(manifest(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    for f in [
        "tests/corpus/clip_with_object.csv",
        "tests/corpus/clip_lafan.csv",
        "tests/corpus/clip_holosoma.npz",
        "tests/corpus/clip_beyondmimic.npz",
    ] {
        clip::load(manifest(f), &LoadOptions::default()).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}

proptest! {
    #![proptest_config(config(300))]

    #[test]
    fn a_truncated_or_corrupted_keyframe_library_is_rejected_with_its_file_and_line_named(
        bytes in input(library_seeds(), 4096)
    ) {
        let path = scratch("library_case.toml");
        std::fs::write(&path, &bytes).unwrap();
        let file = path.display().to_string();
        match Library::load(&path) {
            Ok(lib) => prop_assert!(lib.entries.iter().all(|k| !k.name.is_empty())),
            Err(LibraryError::Parse { file: f, line, .. }) => {
                prop_assert_eq!(f, file);
                prop_assert!(line >= 1);
            }
            Err(e @ (LibraryError::Io { .. } | LibraryError::Empty { .. })) => {
                prop_assert!(e.to_string().contains(&file), "{}", e);
            }
            Err(LibraryError::Invalid { issues }) => {
                for i in &issues {
                    let s = i.to_string();
                    prop_assert!(s.contains(&file), "{}", s);
                }
            }
        }
    }

    #[test]
    fn a_truncated_or_corrupted_csv_clip_is_rejected_with_its_file_line_and_column_named(
        bytes in input(csv_seeds(), 4096)
    ) {
        let path = scratch("clip_case.csv");
        std::fs::write(&path, &bytes).unwrap();
        if let Err(e) = clip::load(&path, &LoadOptions::default()) {
            assert_clip_error_names_file_and_place(&e, &path);
        }
    }

    #[test]
    fn a_truncated_or_corrupted_npz_clip_is_rejected_with_its_file_and_array_named(
        bytes in input(npz_seeds(), 8192)
    ) {
        let path = scratch("clip_case.npz");
        std::fs::write(&path, &bytes).unwrap();
        if let Err(e) = clip::load(&path, &LoadOptions::default()) {
            assert_clip_error_names_file_and_place(&e, &path);
        }
    }
}

// ---- sizes claimed by a header ---------------------------------------------------------------------------------

/// An `.npy` member holding `header` (a Python dict literal) and `payload`.
fn npy(header: &str, payload: &[u8]) -> Vec<u8> {
    let mut h = header.to_string();
    // Version 1.0: magic, version, u16 header length; the header is padded to 64 bytes and ends in '\n'.
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    out.extend_from_slice(payload);
    out
}

fn write_npz(name: &str, members: &[(&str, Vec<u8>)]) -> PathBuf {
    use std::io::Write;
    let path = scratch(name);
    let mut z = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
    for (m, bytes) in members {
        z.start_file(
            format!("{m}.npy"),
            zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored),
        )
        .unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
    path
}

fn fps_member() -> (&'static str, Vec<u8>) {
    (
        "fps",
        npy(
            "{'descr': '<i8', 'fortran_order': False, 'shape': (), }",
            &50i64.to_le_bytes(),
        ),
    )
}

fn expect_invalid(path: &Path, array: &str) -> String {
    let e = clip::load(path, &LoadOptions::default()).expect_err("must be refused");
    let msg = e.to_string();
    assert!(
        matches!(&e, ClipError::Invalid { column, .. } if column == array),
        "{msg}"
    );
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    msg
}

#[test]
fn an_npz_array_claiming_billions_of_frames_is_refused_before_anything_that_size_is_allocated() {
    // 10⁹ × 36 doubles would be 288 GB; the member holds one row.
    let jp = npy(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000, 36), }",
        &[0u8; 36 * 8],
    );
    let path = write_npz("huge_shape.npz", &[fps_member(), ("joint_pos", jp)]);
    expect_invalid(&path, "joint_pos");
}

#[test]
fn an_npz_shape_whose_element_count_overflows_is_refused_instead_of_indexing_past_the_data() {
    // 2⁶² × 36 wraps to 0 elements in 64 bits: the array reads as empty while claiming 2⁶² frames.
    let jp = npy(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (4611686018427387904, 36), }",
        &[],
    );
    let path = write_npz("overflow_shape.npz", &[fps_member(), ("joint_pos", jp)]);
    let msg = expect_invalid(&path, "joint_pos");
    assert!(msg.contains("shape"), "{msg}");
}

#[test]
fn a_pelvis_named_past_the_bodies_of_body_pos_w_is_refused_naming_body_names() {
    let f = |n: f64| n.to_le_bytes();
    let frames = 3;
    let mut jp = Vec::new();
    for _ in 0..frames {
        for j in kino_robot::JOINTS {
            jp.extend_from_slice(&f(j.default_q));
        }
    }
    let mut bq = Vec::new();
    for _ in 0..frames {
        bq.extend_from_slice(&[f(1.0), f(0.0), f(0.0), f(0.0)].concat());
    }
    let path = write_npz(
        "pelvis_past_bodies.npz",
        &[
            fps_member(),
            (
                "joint_pos",
                npy(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 29), }",
                    &jp,
                ),
            ),
            (
                "body_pos_w",
                npy(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 1, 3), }",
                    &vec![0u8; frames * 3 * 8],
                ),
            ),
            (
                "body_quat_w",
                npy(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 1, 4), }",
                    &bq,
                ),
            ),
            (
                "body_names",
                npy(
                    "{'descr': '<U6', 'fortran_order': False, 'shape': (2,), }",
                    &"torso_pelvis"
                        .chars()
                        .flat_map(|c| (c as u32).to_le_bytes())
                        .collect::<Vec<_>>(),
                ),
            ),
        ],
    );
    expect_invalid(&path, "body_names");
}

#[test]
fn a_csv_clip_of_a_million_rows_of_garbage_stops_at_the_first_bad_line() {
    // Rows are parsed one at a time: the error comes at line 2 however long the file is.
    let header = std::fs::read_to_string(manifest("tests/corpus/clip_with_object.csv")).unwrap();
    let header = header.lines().next().unwrap();
    let mut text = format!("{header}\n");
    text.push_str(&"x\n".repeat(1_000_000));
    let e = clip::parse_csv(Path::new("big.csv"), &text, &LoadOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            ClipError::Invalid {
                at: Position::Line(2),
                ..
            }
        ),
        "{e}"
    );
}
