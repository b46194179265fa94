//! Clip loading: the three layouts agree on the real box clip; malformed clips are refused with file, line or
//! frame, and column.
mod common;

use std::io::Write;
use std::path::Path;

use common::*;
use kino_keyframes::clip::{self, ClipFormat, LoadOptions};
use npyz::WriterBuilder;

const CSV: &str = "g1_omomo_sub3_largebox_003_w_obj.csv";
const NPZ: &str = "g1_omomo_sub3_largebox_003_w_obj.npz";

fn max_diff<const N: usize>(a: &[[f64; N]], b: &[[f64; N]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn the_npz_and_csv_versions_of_the_box_clip_load_to_the_same_motion() {
    let opts = LoadOptions::default();
    let a = clip::load(motion(NPZ), &opts).unwrap();
    let b = clip::load(motion(CSV), &opts).unwrap();
    assert_eq!((a.format, b.format), (ClipFormat::Npz, ClipFormat::Csv));
    assert_eq!((a.frames(), b.frames()), (325, 325));
    assert_eq!(a.fps, 50.0);
    assert!((b.fps - 50.0).abs() < 1e-9, "{}", b.fps);
    // The CSV has 6 decimals.
    assert!(max_diff(&a.root_pos, &b.root_pos) < 1e-6);
    assert!(max_diff(&a.root_quat, &b.root_quat) < 2e-6);
    assert!(max_diff(&a.q, &b.q) < 1e-6);
    let (oa, ob) = (a.object.unwrap(), b.object.unwrap());
    assert!(max_diff(&oa.pos, &ob.pos) < 1e-6);
    assert!(max_diff(&oa.quat, &ob.quat) < 2e-6);
    // README: the box rests at z 0.183–0.184 m at the start.
    assert!((oa.pos[0][2] - 0.184).abs() < 0.002, "{:?}", oa.pos[0]);
}

#[test]
fn the_robot_only_csv_has_no_object() {
    let c = clip::load(
        motion("g1_omomo_sub3_largebox_003_robot_only.csv"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(c.frames(), 325);
    assert!(c.object.is_none());
}

/// The box clip rewritten in the LAFAN1 layout (x y z qx qy qz qw + 29 joints, no header).
fn lafan_text() -> String {
    let text = std::fs::read_to_string(motion(CSV)).unwrap();
    let mut out = String::new();
    for line in text.lines().skip(1) {
        let v: Vec<&str> = line.split(',').collect();
        let mut row: Vec<&str> = vec![v[1], v[2], v[3], v[5], v[6], v[7], v[4]];
        row.extend(&v[8..37]);
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

#[test]
fn a_lafan_csv_loads_like_the_header_csv_at_the_rate_given_and_defaults_to_30_fps() {
    let dir = temp_dir("lafan");
    let p = dir.join("box_lafan.csv");
    std::fs::write(&p, lafan_text()).unwrap();
    let csv = clip::load(motion(CSV), &LoadOptions::default()).unwrap();
    let l = clip::load(
        &p,
        &LoadOptions {
            fps: Some(50.0),
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(l.format, ClipFormat::Lafan);
    assert_eq!(l.fps, 50.0);
    assert!(max_diff(&l.root_pos, &csv.root_pos) < 1e-12);
    assert!(max_diff(&l.root_quat, &csv.root_quat) < 1e-12);
    assert!(max_diff(&l.q, &csv.q) < 1e-12);
    assert!(l.object.is_none());
    let d = clip::load(&p, &LoadOptions::default()).unwrap();
    assert_eq!(d.fps, 30.0);
}

/// Rewrite field `col` (0-based) of file line `line` (1-based) of the header CSV.
fn edit_csv(line: usize, f: impl Fn(&mut Vec<String>)) -> String {
    let text = std::fs::read_to_string(motion(CSV)).unwrap();
    let mut out = String::new();
    for (i, l) in text.lines().enumerate() {
        if i + 1 == line {
            let mut v: Vec<String> = l.split(',').map(String::from).collect();
            f(&mut v);
            out.push_str(&v.join(","));
        } else {
            out.push_str(l);
        }
        out.push('\n');
    }
    out
}

fn load_err(dir: &Path, name: &str, text: &str, opts: &LoadOptions) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    let e = clip::load(&p, opts)
        .expect_err("malformed clip must be refused")
        .to_string();
    assert!(e.contains(p.to_str().unwrap()), "error names the file: {e}");
    e
}

#[test]
fn malformed_csv_clips_are_refused_with_file_line_and_column() {
    let dir = temp_dir("malformed_csv");
    let o = LoadOptions::default();
    // Column index 11 = left_knee_joint (time, 3 root pos, 4 root quat, then SDK joints 0..).
    let e = load_err(
        &dir,
        "short.csv",
        &edit_csv(5, |v| {
            v.pop();
        }),
        &o,
    );
    assert!(
        e.contains("line 5") && e.contains("expected 44 columns, found 43"),
        "{e}"
    );
    let e = load_err(&dir, "nan.csv", &edit_csv(7, |v| v[11] = "nan".into()), &o);
    assert!(
        e.contains("line 7") && e.contains("column left_knee_joint") && e.contains("not finite"),
        "{e}"
    );
    let e = load_err(&dir, "text.csv", &edit_csv(8, |v| v[2] = "abc".into()), &o);
    assert!(
        e.contains("line 8") && e.contains("column root_y") && e.contains("cannot parse"),
        "{e}"
    );
    let e = load_err(&dir, "quat.csv", &edit_csv(9, |v| v[4] = "2.0".into()), &o);
    assert!(
        e.contains("line 9") && e.contains("column root_qw") && e.contains("norm"),
        "{e}"
    );
    let e = load_err(
        &dir,
        "objquat.csv",
        &edit_csv(9, |v| v[40] = "0.0".into()),
        &o,
    );
    assert!(e.contains("line 9") && e.contains("column obj_qw"), "{e}");
    let e = load_err(
        &dir,
        "limit.csv",
        &edit_csv(11, |v| v[11] = "4.0".into()),
        &o,
    );
    assert!(
        e.contains("line 11")
            && e.contains("column left_knee_joint")
            && e.contains("outside its limits"),
        "{e}"
    );
    let e = load_err(&dir, "time.csv", &edit_csv(3, |v| v[0] = "0.0".into()), &o);
    assert!(e.contains("line 3") && e.contains("column time_s"), "{e}");
    let e = load_err(
        &dir,
        "fps.csv",
        &edit_csv(0, |_| ()),
        &LoadOptions {
            fps: Some(0.0),
            ..o
        },
    );
    assert!(e.contains("frame rate 0"), "{e}");
    let header_only = "time_s,root_x\n0.0,1.0\n";
    let e = load_err(&dir, "header.csv", header_only, &o);
    assert!(
        e.contains("line 1") && e.contains("root_y") && e.contains("missing"),
        "{e}"
    );
}

#[test]
fn a_joint_just_at_its_limit_is_accepted_but_one_far_outside_is_not() {
    let dir = temp_dir("limits");
    let p = dir.join("edge.csv");
    // waist_pitch_joint (column 22) sits at its 0.52 limit in the clip; 0.55 is within the 0.1 rad margin.
    std::fs::write(&p, edit_csv(4, |v| v[22] = "0.55".into())).unwrap();
    assert!(clip::load(&p, &LoadOptions::default()).is_ok());
    let e = load_err(
        &dir,
        "far.csv",
        &edit_csv(4, |v| v[22] = "0.70".into()),
        &LoadOptions::default(),
    );
    assert!(
        e.contains("line 4") && e.contains("waist_pitch_joint"),
        "{e}"
    );
}

#[test]
fn malformed_lafan_clips_are_refused_with_line_and_column() {
    let dir = temp_dir("malformed_lafan");
    let text = lafan_text();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[2] = lines[2].split(',').take(35).collect::<Vec<_>>().join(",");
    let e = load_err(
        &dir,
        "cols.csv",
        &(lines.join("\n") + "\n"),
        &LoadOptions::default(),
    );
    assert!(
        e.contains("line 3") && e.contains("expected 36 columns, found 35"),
        "{e}"
    );
    let e = load_err(
        &dir,
        "fps.csv",
        &text,
        &LoadOptions {
            fps: Some(-30.0),
            ..LoadOptions::default()
        },
    );
    assert!(e.contains("--fps") && e.contains("-30"), "{e}");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut v: Vec<String> = lines[5].split(',').map(String::from).collect();
    v[6] = "0.1".into(); // qw
    lines[5] = v.join(",");
    let e = load_err(
        &dir,
        "quat.csv",
        &(lines.join("\n") + "\n"),
        &LoadOptions::default(),
    );
    assert!(e.contains("line 6") && e.contains("norm"), "{e}");
}

/// Write an NPZ with the given float64 arrays (and `fps`).
fn write_npz(path: &Path, fps: i64, arrays: &[(&str, Vec<u64>, Vec<f64>)]) {
    let file = std::fs::File::create(path).unwrap();
    let mut zip = zip::ZipWriter::new(std::io::BufWriter::new(file));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    zip.start_file("fps.npy", opts).unwrap();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[1])
        .writer(&mut zip)
        .begin_nd()
        .unwrap();
    w.push(&fps).unwrap();
    w.finish().unwrap();
    for (name, shape, data) in arrays {
        zip.start_file(format!("{name}.npy"), opts).unwrap();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut zip)
            .begin_nd()
            .unwrap();
        w.extend(data.iter().copied()).unwrap();
        w.finish().unwrap();
    }
    zip.finish().unwrap().flush().unwrap();
}

fn box_joint_pos() -> Vec<f64> {
    let c = clip::load(motion(NPZ), &LoadOptions::default()).unwrap();
    (0..c.frames())
        .flat_map(|t| {
            c.root_pos[t]
                .into_iter()
                .chain(c.root_quat[t])
                .chain(c.q[t])
        })
        .collect()
}

#[test]
fn a_deflated_npz_written_here_loads_and_a_nan_in_it_is_refused_with_frame_and_column() {
    let dir = temp_dir("npz");
    let jp = box_joint_pos();
    let frames = (jp.len() / 36) as u64;
    let good = dir.join("good.npz");
    write_npz(&good, 50, &[("joint_pos", vec![frames, 36], jp.clone())]);
    let c = clip::load(&good, &LoadOptions::default()).unwrap();
    assert_eq!((c.frames(), c.fps), (325, 50.0));
    assert!(c.object.is_none());

    let mut bad = jp.clone();
    bad[3 * 36 + 19] = f64::NAN; // frame 3, joint 12 (after 7 root values)
    let p = dir.join("nan.npz");
    write_npz(&p, 50, &[("joint_pos", vec![frames, 36], bad)]);
    let e = clip::load(&p, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("nan.npz")
            && e.contains("frame 3")
            && e.contains("joint_pos[19]")
            && e.contains("not finite"),
        "{e}"
    );

    let p = dir.join("fps0.npz");
    write_npz(&p, 0, &[("joint_pos", vec![frames, 36], jp.clone())]);
    let e = clip::load(&p, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("fps0.npz") && e.contains("column fps") && e.contains("frame rate 0"),
        "{e}"
    );

    let p = dir.join("width.npz");
    write_npz(&p, 50, &[("joint_pos", vec![frames * 2, 18], jp.clone())]);
    let e = clip::load(&p, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("joint_pos") && e.contains("expected [T, 36] or [T, 29]"),
        "{e}"
    );

    let mut q = jp;
    q[10 * 36 + 3] = 3.0; // frame 10, root qw
    let p = dir.join("quat.npz");
    write_npz(&p, 50, &[("joint_pos", vec![frames, 36], q)]);
    let e = clip::load(&p, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("frame 10") && e.contains("joint_pos[3]") && e.contains("norm"),
        "{e}"
    );
}

#[test]
fn a_plain_beyondmimic_npz_takes_its_root_from_the_first_body_when_names_are_absent() {
    let dir = temp_dir("beyondmimic");
    let c = clip::load(motion(NPZ), &LoadOptions::default()).unwrap();
    let t = c.frames() as u64;
    let joints: Vec<f64> = c.q.iter().flatten().copied().collect();
    // Two bodies, the pelvis first (BeyondMimic's order), then another.
    let mut bp = Vec::new();
    let mut bq = Vec::new();
    for i in 0..c.frames() {
        bp.extend(c.root_pos[i]);
        bp.extend([9.0, 9.0, 9.0]);
        bq.extend(c.root_quat[i]);
        bq.extend([1.0, 0.0, 0.0, 0.0]);
    }
    let p = dir.join("bm.npz");
    write_npz(
        &p,
        50,
        &[
            ("joint_pos", vec![t, 29], joints),
            ("body_pos_w", vec![t, 2, 3], bp),
            ("body_quat_w", vec![t, 2, 4], bq),
        ],
    );
    let d = clip::load(&p, &LoadOptions::default()).unwrap();
    assert_eq!(d.root_pos, c.root_pos);
    assert!(max_diff(&d.root_quat, &c.root_quat) < 1e-12);
    assert_eq!(d.q, c.q);
}
