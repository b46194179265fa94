//! The box's AprilTags: the scene's textures are this crate's tag images (the box's pose from rendered views of
//! them is checked in benchmarks/tests/perception.rs, beside `kino bench perception`).

use std::path::PathBuf;

use kino_perception::registry::{BOX_TAG_IDS, BOX_TAG_IMAGE_M};
use kino_perception::tags::{tag36h11, TOTAL_CELLS};

/// Pixels per tag cell of the scene's textures (200 × 200 images).
const PX_PER_CELL: usize = 20;

/// Width, height and RGB8 pixels of a PNG (compared by pixels: the encoder's bytes may differ between builds).
fn decode(path: &std::path::Path) -> (usize, usize, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut r = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0u8; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width as usize, info.height as usize, buf)
}

/// The task scenes (those of the MuJoCo crate), found from this crate's directory: perception depends on no other
/// workspace crate.
fn scenes_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../sim_mujoco/scenes"))
}

fn tags_dir() -> PathBuf {
    scenes_dir().join("tags")
}

#[test]
fn the_box_tag_textures_of_the_scene_are_the_tags_this_crate_renders() {
    // KINO_WRITE_TAGS=1 writes them (after a change of size or ids).
    let write = std::env::var_os("KINO_WRITE_TAGS").is_some();
    for id in BOX_TAG_IDS {
        let name = format!("tag36h11_{id}.png");
        let t = tag36h11(id).unwrap();
        if write {
            std::fs::create_dir_all(tags_dir()).unwrap();
            t.write_png(PX_PER_CELL, &tags_dir().join(&name)).unwrap();
        }
        let path = tags_dir().join(&name);
        let (w, h, pixels) = decode(&path);
        let (n, grey) = t.scaled(PX_PER_CELL);
        assert_eq!((w, h), (n, n), "{}", path.display());
        let want: Vec<u8> = grey.iter().flat_map(|&v| [v, v, v]).collect();
        assert!(
            pixels == want,
            "{name} is not tag36h11 id {id} at {PX_PER_CELL} px a cell: run with KINO_WRITE_TAGS=1"
        );
    }
    // The scene's tag sheets are the registry's size.
    let xml = std::fs::read_to_string(scenes_dir().join("g1_box_bucket.xml")).unwrap();
    let half = BOX_TAG_IMAGE_M / 2.0;
    assert!(
        xml.contains(&format!("{half} {half}")),
        "tag sheets of {BOX_TAG_IMAGE_M} m ({TOTAL_CELLS} cells) in the scene"
    );
}
