//! `kino eval --map-out`: a 2×2 success-rate map (four trials of the box task on the kinematic plant, ~1 minute)
//! gives one JSON cell per placement target with rates in 0..1, and a PNG of the map's size that is not blank.
//!
//! The process binaries (sim, control, retarget, path_planner, executive) are found next to the `kino` binary, as
//! `kino demo` finds them.

use std::collections::HashSet;
use std::path::PathBuf;
use std::process::Command;

fn kino() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_kino"))
}

fn need_binaries() {
    let dir = kino().parent().unwrap().to_path_buf();
    for b in ["sim", "control", "retarget", "path_planner", "executive"] {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: build the workspace first (cargo build --release --workspace --bins)",
            dir.join(b).display()
        );
    }
}

#[test]
fn eval_map_writes_a_success_rate_png_and_json_cells() {
    need_binaries();
    let dir = std::env::temp_dir().join(format!("t-eval-map-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("map.png");
    let out = Command::new(kino())
        .args(["eval", "--map-out"])
        .arg(&png)
        .args(["--grid", "2", "--trials-per-cell", "1", "--json"])
        .output()
        .expect("running kino eval");
    assert!(
        out.status.success(),
        "kino eval failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "kino eval printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });

    // The JSON: four cells (±1 m around the box at 1.5,0), one trial each, rates in 0..1.
    let map = &v["map"];
    assert_eq!(map["grid"], 2, "{v}");
    assert_eq!(map["png"].as_str(), Some(png.to_str().unwrap()));
    let cells = map["cells"].as_array().expect("map.cells");
    assert_eq!(cells.len(), 4, "{v}");
    let mut targets = Vec::new();
    for c in cells {
        let t = c["target"].as_array().expect("cell target");
        let (x, y) = (t[0].as_f64().unwrap(), t[1].as_f64().unwrap());
        let d = (x - 1.5).hypot(y);
        assert!(
            (0.2..=2.0).contains(&d),
            "target {x},{y} is {d} m from the box"
        );
        targets.push([(x * 10.0).round() as i64, (y * 10.0).round() as i64]);
        assert_eq!(c["trials"], 1, "{c}");
        let s = c["successes"].as_u64().expect("successes");
        assert!(s <= 1, "{c}");
        let r = c["rate"].as_f64().expect("rate");
        assert!((0.0..=1.0).contains(&r), "{c}");
    }
    targets.sort();
    assert_eq!(
        targets,
        vec![[5, -10], [5, 10], [25, -10], [25, 10]],
        "targets (dm): (0.5 | 2.5, ±1.0) m"
    );
    assert_eq!(v["trials"], 4, "{v}");
    assert_eq!(v["results"].as_array().map(Vec::len), Some(4));
    for k in ["approach", "pick", "place", "end_to_end"] {
        let r = v["success"][k]
            .as_f64()
            .unwrap_or_else(|| panic!("success.{k}: {v}"));
        assert!((0.0..=1.0).contains(&r), "success.{k} = {r}");
    }
    let successes: u64 = cells.iter().map(|c| c["successes"].as_u64().unwrap()).sum();
    assert!(
        (v["success"]["end_to_end"].as_f64().unwrap() - successes as f64 / 4.0).abs() < 1e-9,
        "end_to_end agrees with the cells: {v}"
    );

    // The PNG: decodes, has the size the JSON names, and is not blank.
    let bytes = std::fs::read(&png).expect("the PNG was written");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .expect("decodes as PNG")
        .to_rgb8();
    let size = map["size"].as_array().expect("map.size");
    assert_eq!(
        (img.width() as u64, img.height() as u64),
        (size[0].as_u64().unwrap(), size[1].as_u64().unwrap())
    );
    assert_eq!((img.width(), img.height()), (900, 850));
    let colours: HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    assert!(
        colours.len() > 50,
        "only {} distinct colours: a blank image",
        colours.len()
    );
    // The colour bar's two ends (viridis) are both drawn.
    assert!(colours.contains(&[68, 1, 84]) && colours.contains(&[253, 231, 37]));
    let _ = std::fs::remove_dir_all(&dir);
}
