//! What the G1's head camera renders is what the perception pipeline measures: the box's AprilTags in the head
//! camera's image, with the camera placed by the description's kinematics and the D435's nominal intrinsics, give
//! the box's pose as MuJoCo has it.
use glam::DVec3;
use ipc_schemas::geom::{angle_diff, quat_yaw_of};
use kino_perception::{CameraIntrinsics, Registry, TagDetector};
use kino_robot::head_camera::{d435_focal_px, HeadCamera, D435_COLOR_VFOV_DEG};
use kino_robot::Model;
use kino_sim_mujoco::{
    scenes_dir, Camera, CameraConfig, CameraView, Layout, MujocoPlant, PlantOptions, RobotConfig,
    SceneSpec,
};
use std::f64::consts::{FRAC_PI_2, PI};

#[test]
fn the_box_pose_from_the_head_cameras_tags_matches_the_simulator_within_2_cm_and_2_degrees() {
    let robot = kino_rt::paths::shared_dir().join("robots/g1/g1_mjlab_nomesh.xml");
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot);
    let mut plant =
        MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default()).unwrap();
    let cfg = CameraConfig {
        view: CameraView::Head,
        width: 640,
        height: 480,
        ..CameraConfig::default()
    };
    let mut cam = Camera::new(&plant, cfg).unwrap();
    let intr = CameraIntrinsics::from_fovy(640, 480, D435_COLOR_VFOV_DEG);
    assert!((intr.fy - d435_focal_px(480)).abs() < 1e-9);
    let mut det = TagDetector::new(intr, 1).unwrap();
    let reg = Registry::task_box();
    let mut head = HeadCamera::new(Model::g1()).unwrap();
    // Then the box at the pick stance's 0.5 m, where the camera sees only its top; then upside down, showing the
    // tag underneath (the box turned half a turn about x: a test's set-up, before any physics step).
    for (x, y, box_yaw, flipped) in [
        (1.3, 0.1, 0.35, false),
        (1.0, -0.2, -0.5, false),
        (1.8, 0.0, 0.0, false),
        (0.5, 0.0, 0.0, false),
        (0.55, 0.05, 0.3, false),
        (0.9, 0.0, 0.0, true),
        (1.0, 0.1, 0.4, true),
        // Turned a quarter, a half and three quarters: the other vertical faces' tags, upright and upside down.
        (1.3, 0.0, FRAC_PI_2, false),
        (1.3, 0.0, PI, false),
        (1.3, 0.0, -FRAC_PI_2, false),
        (1.3, 0.0, FRAC_PI_2, true),
        (1.3, 0.0, PI, true),
        (1.3, 0.0, -FRAC_PI_2, true),
    ] {
        plant
            .place(&Layout {
                robot_pos: [0.0, 0.0, 0.76],
                robot_yaw: 0.0,
                robot_joints: Some(kino_robot::default_pose()),
                object: Some(([x, y, 0.204], box_yaw)),
            })
            .unwrap();
        if flipped {
            let m = plant.model().clone();
            let j = m
                .name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_JOINT, "box_joint")
                .unwrap();
            let a = m.jnt_qposadr()[j] as usize;
            let q = plant.data_mut().qpos_mut();
            // Yaw, then half a turn about the box's x axis: w x y z of Rz(yaw)·Rx(π).
            let (s, c) = (0.5 * box_yaw).sin_cos();
            q[a + 3..a + 7].copy_from_slice(&[0.0, c, s, 0.0]);
        }
        plant.data_mut().forward();
        let mut rgb = vec![0u8; cam.frame_bytes()];
        cam.render_rgb(&mut plant, &mut rgb).unwrap();
        if std::env::var_os("KINO_SAVE").is_some() {
            kino_sim_mujoco::camera::save_png(
                std::path::Path::new(&format!("/tmp/head_{x}.png")),
                640,
                480,
                &rgb,
            )
            .unwrap();
        }
        let seen = det.detect_rgb(&rgb, |id| reg.tag_size(id)).unwrap();
        let (cr, cp) = head.optical_pose(&plant.configuration().0);
        let (_, p, q) = reg.best_object_pose(&seen, cr, cp).unwrap_or_else(|| {
            panic!(
                "box at ({x}, {y}): no tag in the head camera's view ({} detections)",
                seen.len()
            )
        });
        let o = plant.object_state().unwrap();
        let truth = DVec3::new(o.pos[0] as f64, o.pos[1] as f64, o.pos[2] as f64);
        let err = (p - truth).length();
        let tq = glam::DQuat::from_xyzw(
            o.quat[1] as f64,
            o.quat[2] as f64,
            o.quat[3] as f64,
            o.quat[0] as f64,
        );
        let rot_err = q.angle_between(tq).to_degrees();
        let q = [q.w as f32, q.x as f32, q.y as f32, q.z as f32];
        let yerr = angle_diff(quat_yaw_of(&q), quat_yaw_of(&o.quat))
            .abs()
            .to_degrees();
        eprintln!(
            "box ({x}, {y}, yaw {box_yaw}): {:.1} mm, yaw {yerr:.2}°, rotation {rot_err:.2}°, tags {:?}",
            err * 1000.0,
            seen.iter().map(|s| s.id).collect::<Vec<_>>()
        );
        assert!(
            err < 0.02 && yerr < 2.0 && rot_err < 2.0,
            "box ({x}, {y}, yaw {box_yaw}, flipped {flipped}): {:.1} mm, yaw {yerr:.2}°, rotation {rot_err:.2}°",
            err * 1000.0
        );
    }
}
