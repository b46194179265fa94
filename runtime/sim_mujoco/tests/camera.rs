//! The offscreen cameras (EGL + Mesa software rendering): the third-person view with the robot in it, and the head
//! camera looking at what is in front of the robot.
mod common;
use common::*;
use kino_sim_mujoco::{
    camera::save_png, scenes_dir, Camera, CameraConfig, CameraView, Layout, MujocoPlant,
    PlantOptions, RobotConfig, SceneSpec,
};

#[test]
fn the_camera_renders_the_robot_and_a_png_is_written() {
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot_12dof());
    let mut plant =
        MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default()).unwrap();
    let cfg = CameraConfig::default();
    let mut cam = Camera::new(&plant, cfg).unwrap();
    let mut with_robot = vec![0u8; cam.frame_bytes()];
    cam.render_rgb(&mut plant, &mut with_robot).unwrap();

    let out = std::env::temp_dir().join(format!("kino_sim_camera_{}.png", std::process::id()));
    save_png(&out, cfg.width, cfg.height, &with_robot).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    println!("camera image: {}", out.display());

    // The same view with the robot moved 50 m away: the pixels that change are the robot's.
    let (root, _) = plant.root_pose();
    plant.data_mut().qpos_mut()[0] += 50.0;
    plant.data_mut().forward();
    // Keep the camera where it was: look at the old pelvis position.
    let mut cam2 = Camera::new(
        &plant,
        CameraConfig {
            lookat_offset: [
                cfg.lookat_offset[0] - 50.0,
                cfg.lookat_offset[1],
                cfg.lookat_offset[2],
            ],
            ..cfg
        },
    )
    .unwrap();
    let mut without = vec![0u8; cam2.frame_bytes()];
    cam2.render_rgb(&mut plant, &mut without).unwrap();
    assert!(root[2] > 0.7);

    let (w, h) = (cfg.width as usize, cfg.height as usize);
    let (mut n, mut sx, mut sy) = (0usize, 0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = 3 * (y * w + x);
            let d: i32 = (0..3)
                .map(|c| (with_robot[i + c] as i32 - without[i + c] as i32).abs())
                .sum();
            if d > 30 {
                n += 1;
                sx += x;
                sy += y;
            }
        }
    }
    let frac = n as f64 / (w * h) as f64;
    println!("robot covers {:.1} % of the image", 100.0 * frac);
    assert!(
        frac > 0.02,
        "the robot covers only {:.2} % of the image",
        100.0 * frac
    );
    assert!(
        frac < 0.6,
        "most of the image changed ({:.1} %): not a robot silhouette",
        100.0 * frac
    );
    // The camera looks at the pelvis: the robot's pixels are centred in the image.
    let (cx, cy) = (
        sx as f64 / n as f64 / w as f64,
        sy as f64 / n as f64 / h as f64,
    );
    assert!(
        (0.3..0.7).contains(&cx) && (0.2..0.8).contains(&cy),
        "robot centroid at ({cx:.2}, {cy:.2}) of the frame"
    );
    // The image is not blank: the floor, the sky and the robot give many colours.
    let distinct: std::collections::HashSet<[u8; 3]> =
        with_robot.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert!(distinct.len() > 50, "{} colours", distinct.len());
}

#[test]
fn a_frame_larger_than_the_offscreen_buffer_is_refused() {
    let plant = MujocoPlant::load(
        &SceneSpec::file(scene_12dof()),
        RobotConfig::default(),
        PlantOptions::default(),
    )
    .unwrap();
    let err = Camera::new(
        &plant,
        CameraConfig {
            width: 1280,
            height: 720,
            ..CameraConfig::default()
        },
    );
    assert!(err.is_err());
}

/// Pixels that differ between two RGB images of `w` wide, and their centroid as fractions of the frame.
fn changed(a: &[u8], b: &[u8], w: usize) -> (f64, f64, f64) {
    let (mut n, mut sx, mut sy) = (0usize, 0usize, 0usize);
    for (p, (pa, pb)) in a.chunks(3).zip(b.chunks(3)).enumerate() {
        let d: i32 = (0..3).map(|c| (pa[c] as i32 - pb[c] as i32).abs()).sum();
        if d > 30 {
            n += 1;
            sx += p % w;
            sy += p / w;
        }
    }
    let h = a.len() / 3 / w;
    let n1 = n.max(1) as f64;
    (
        n as f64 / (w * h) as f64,
        sx as f64 / n1 / w as f64,
        sy as f64 / n1 / h as f64,
    )
}

#[test]
fn the_head_camera_sees_the_box_in_front_of_the_robot_and_not_when_the_robot_faces_away() {
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot_12dof());
    let mut plant =
        MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default()).unwrap();
    let cfg = CameraConfig {
        view: CameraView::Head,
        ..CameraConfig::default()
    };
    let mut cam = Camera::new(&plant, cfg).unwrap();
    let layout = |x: f64| Layout {
        robot_pos: [0.0, 0.0, 0.793],
        robot_yaw: 0.0,
        robot_joints: None,
        object: Some(([x, 0.0, 0.204], 0.0)),
    };
    let mut shot = |plant: &mut MujocoPlant, x: f64| {
        plant.place(&layout(x)).unwrap();
        plant.data_mut().forward();
        let mut buf = vec![0u8; cam.frame_bytes()];
        cam.render_rgb(plant, &mut buf).unwrap();
        buf
    };
    let ahead = shot(&mut plant, 1.3);
    let behind = shot(&mut plant, -3.0);
    let out = std::env::temp_dir().join(format!("kino_head_camera_{}.png", std::process::id()));
    save_png(&out, cfg.width, cfg.height, &ahead).unwrap();
    println!("head camera image: {}", out.display());
    // The D435 looks 47.6° down from the torso's forward axis: a box 1.3 m ahead fills a good part of the view,
    // centred left-right; one behind the robot is not in it at all.
    let (frac, cx, cy) = changed(&ahead, &behind, cfg.width as usize);
    println!("the box covers {:.1} % at ({cx:.2}, {cy:.2})", 100.0 * frac);
    assert!(
        frac > 0.05 && frac < 0.8,
        "box pixels {:.1} %",
        100.0 * frac
    );
    assert!((0.4..0.6).contains(&cx), "box centred left-right: {cx:.2}");
    assert!(
        (0.1..0.7).contains(&cy),
        "box in the view's middle band: {cy:.2}"
    );
    // Turning the robot 180° puts the box behind it.
    plant
        .place(&Layout {
            robot_yaw: std::f64::consts::PI,
            ..layout(1.3)
        })
        .unwrap();
    plant.data_mut().forward();
    let mut turned = vec![0u8; cam.frame_bytes()];
    cam.render_rgb(&mut plant, &mut turned).unwrap();
    let (frac, _, _) = changed(&turned, &behind, cfg.width as usize);
    assert!(
        frac < 0.01,
        "facing away, the box is out of view: {:.2} %",
        100.0 * frac
    );
}
