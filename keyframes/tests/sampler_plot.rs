//! The training sampling table (JSON + NPZ) and the keyframe-selection figure.
mod common;

use common::*;
use kino_keyframes::bodies::G1Kinematics;
use kino_keyframes::sampler::{uniform_baseline, SamplerParams, SamplingTable};
use kino_keyframes::{plot, process_clip, ExtractOptions};

#[test]
fn the_table_mixes_salient_and_uniform_future_goals_at_the_configured_ratio() {
    let salient = [0, 40, 90, 149];
    let p = SamplerParams {
        salient_ratio: 0.3,
        draws: 4000,
        ..SamplerParams::default()
    };
    let t = SamplingTable::build("synthetic", 50.0, 150, &salient, &p).unwrap();
    assert_eq!(t.next_salient[0], 40);
    assert_eq!(t.next_salient[40], 90);
    assert_eq!(t.next_salient[100], 149);
    assert_eq!(t.next_salient[149], 149);
    assert_eq!(t.horizon_frames, 150);
    let n_sal = t.draws.iter().filter(|d| d.salient).count() as f64 / t.draws.len() as f64;
    assert!((n_sal - 0.3).abs() < 0.03, "salient share {n_sal}");
    for d in &t.draws {
        assert!(d.goal > d.frame && d.goal < 150, "{d:?}");
        if d.salient {
            assert_eq!(d.goal, t.next_salient[d.frame]);
        } else {
            assert!(d.goal - d.frame <= t.horizon_frames);
        }
    }
    // Reproducible from the seed.
    assert_eq!(
        SamplingTable::build("synthetic", 50.0, 150, &salient, &p).unwrap(),
        t
    );
    let other = SamplingTable::build(
        "synthetic",
        50.0,
        150,
        &salient,
        &SamplerParams {
            seed: 1,
            ..p.clone()
        },
    )
    .unwrap();
    assert_ne!(other.draws, t.draws);
    assert!(SamplingTable::build(
        "x",
        50.0,
        150,
        &salient,
        &SamplerParams {
            salient_ratio: 1.5,
            ..p
        }
    )
    .is_err());
}

#[test]
fn the_uniform_baseline_places_a_keyframe_every_one_and_a_half_seconds() {
    assert_eq!(
        uniform_baseline(325, 50.0, 1.5),
        vec![0, 75, 150, 225, 300, 324]
    );
    assert_eq!(uniform_baseline(301, 50.0, 1.5), vec![0, 75, 150, 225, 300]);
}

#[test]
fn the_box_clip_table_is_written_as_json_and_npz_with_the_same_content() {
    let dir = temp_dir("table");
    let r = process_clip(
        &motion("g1_omomo_sub3_largebox_003_w_obj.npz"),
        &ExtractOptions::default(),
        &mut G1Kinematics::new(),
    )
    .unwrap();
    let t = &r.table;
    assert_eq!(t.salient, r.extraction.salient);
    let back: SamplingTable = serde_json::from_str(&t.to_json()).unwrap();
    assert_eq!(&back, t);
    let p = dir.join("box.sampling.npz");
    t.write_npz(&p).unwrap();
    let mut zip = zip::ZipArchive::new(std::fs::File::open(&p).unwrap()).unwrap();
    let read = |zip: &mut zip::ZipArchive<std::fs::File>, n: &str| -> Vec<i64> {
        npyz::NpyFile::new(zip.by_name(&format!("{n}.npy")).unwrap())
            .unwrap()
            .into_vec()
            .unwrap()
    };
    let as_i64 = |v: &[usize]| v.iter().map(|&x| x as i64).collect::<Vec<_>>();
    assert_eq!(read(&mut zip, "salient"), as_i64(&t.salient));
    assert_eq!(read(&mut zip, "next_salient"), as_i64(&t.next_salient));
    assert_eq!(read(&mut zip, "baseline"), as_i64(&t.baseline));
    assert_eq!(
        read(&mut zip, "draw_goal"),
        t.draws.iter().map(|d| d.goal as i64).collect::<Vec<_>>()
    );
    let fps: Vec<f64> = npyz::NpyFile::new(zip.by_name("fps.npy").unwrap())
        .unwrap()
        .into_vec()
        .unwrap();
    assert_eq!(fps, vec![50.0]);
}

/// Share of pixels that differ from white, and number of distinct colours.
fn ink(path: &std::path::Path) -> (f64, usize) {
    let img = image::open(path).unwrap().to_rgb8();
    let mut colours = std::collections::HashSet::new();
    let mut n = 0usize;
    for p in img.pixels() {
        colours.insert(p.0);
        if p.0 != [255, 255, 255] {
            n += 1;
        }
    }
    (
        n as f64 / (img.width() * img.height()) as f64,
        colours.len(),
    )
}

#[test]
fn the_selection_figure_renders_with_and_without_text() {
    let dir = temp_dir("plot");
    let r = process_clip(
        &motion("g1_omomo_sub3_largebox_003_w_obj.csv"),
        &ExtractOptions::default(),
        &mut G1Kinematics::new(),
    )
    .unwrap();
    let bare = dir.join("bare.png");
    let rep = plot::plot_extraction(&bare, &r.extraction, "box", false).unwrap();
    assert!(!rep.labelled);
    let (ink_bare, colours) = ink(&bare);
    assert!(
        ink_bare > 0.01 && colours > 4,
        "ink {ink_bare}, colours {colours}"
    );
    let full = dir.join("full.png");
    let rep = plot::plot_extraction(&full, &r.extraction, "box", true).unwrap();
    assert_eq!(rep.labelled, plot::ensure_font());
    if rep.labelled {
        assert!(ink(&full).0 > ink_bare, "text adds ink");
    }
}
