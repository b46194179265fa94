//! `kino bench perception`: the box's pose from its AprilTags in head-camera-like views rendered by MuJoCo
//! (640×480, the scene's field of view), against the simulator's pose of the box; and the detector's rate on one
//! core.

use std::time::Instant;

use anyhow::{Context, Result};
use glam::{DMat3, DQuat, DVec3};
use kino_perception::{CameraIntrinsics, Registry, TagDetector};
use kino_sim_mujoco::{
    scenes_dir, Camera, CameraConfig, CameraView, Layout, MujocoPlant, PlantOptions, RobotConfig,
    SceneSpec,
};
use serde::Serialize;

use crate::stats::Spread;

/// Image size of the views (the D435's colour stream at 640×480).
pub const WIDTH: usize = 640;
pub const HEIGHT: usize = 480;
/// Height of the camera, m (the G1's head camera stands ≈ 1.2 m high).
const EYE_Z: f64 = 1.2;

/// One view's result.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ViewError {
    pub distance_m: f64,
    pub box_yaw_deg: f64,
    pub tags_seen: usize,
    pub pos_err_mm: f64,
    pub yaw_err_deg: f64,
}

/// What a sweep of views measured.
pub struct Sweep {
    /// Per view with an accepted tag.
    pub errors: Vec<ViewError>,
    /// Views in which no tag was accepted.
    pub missed: usize,
    /// The rendered frames (RGB8) and their camera, for a rate measurement.
    pub frames: Vec<Vec<u8>>,
    pub intrinsics: CameraIntrinsics,
}

/// The camera frame (x right, y down, z forward) and position of a MuJoCo free camera.
pub fn free_camera_pose(
    lookat: DVec3,
    distance: f64,
    azimuth_deg: f64,
    elevation_deg: f64,
) -> (DMat3, DVec3) {
    let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    let fwd = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    let right = fwd.cross(DVec3::Z).normalize();
    let down = fwd.cross(right);
    (DMat3::from_cols(right, down, fwd), lookat - distance * fwd)
}

/// Views of the task box from `distances` (m, horizontal, from −x at head height, looking at its centre) with the
/// box turned by `yaws` (deg).
pub fn sweep(distances: &[f64], yaws: &[f64]) -> Result<Sweep> {
    let robot = kino_rt::paths::shared_dir().join("robots/g1/g1_mjlab_nomesh.xml");
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot);
    let reg = Registry::task_box();
    let mut out = Vec::new();
    let mut frames = Vec::new();
    let mut missed = 0;
    let mut intrinsics = CameraIntrinsics::from_fovy(WIDTH, HEIGHT, 45.0);
    for &yaw in yaws {
        let mut plant = MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default())
            .context("loading the task scene")?;
        let box_at = DVec3::new(0.0, 0.0, 0.204);
        // The robot stands well away, out of the views.
        plant.place(&Layout {
            robot_pos: [-4.0, 4.0, 0.76],
            robot_yaw: 0.0,
            robot_joints: Some(kino_robot::default_pose()),
            object: Some((box_at.to_array(), yaw.to_radians())),
        })?;
        plant.data_mut().forward();
        let fovy = plant.model().vis().global.fovy as f64;
        intrinsics = CameraIntrinsics::from_fovy(WIDTH, HEIGHT, fovy);
        let mut det = TagDetector::new(intrinsics, 1)?;
        let o = plant.object_state().context("the scene's box")?;
        let truth_p = DVec3::new(o.pos[0] as f64, o.pos[1] as f64, o.pos[2] as f64);
        let truth_q = DQuat::from_xyzw(
            o.quat[1] as f64,
            o.quat[2] as f64,
            o.quat[3] as f64,
            o.quat[0] as f64,
        );
        let (root, _) = plant.root_pose();
        for &d in distances {
            let up = EYE_Z - box_at.z;
            let dist = d.hypot(up);
            let elevation = -(up / d).atan().to_degrees();
            let cfg = CameraConfig {
                view: CameraView::ThirdPerson,
                width: WIDTH as u32,
                height: HEIGHT as u32,
                distance: dist,
                azimuth: 0.0,
                elevation,
                lookat_offset: [box_at.x - root[0], box_at.y - root[1], box_at.z - root[2]],
            };
            let mut cam = Camera::new(&plant, cfg)?;
            let mut rgb = vec![0u8; cam.frame_bytes()];
            cam.render_rgb(&mut plant, &mut rgb)?;
            let (cr, cp) = free_camera_pose(box_at, dist, 0.0, elevation);
            let seen = det.detect_rgb(&rgb, |id| reg.tag_size(id))?;
            match reg.best_object_pose(&seen, cr, cp) {
                None => missed += 1,
                Some((_, p, q)) => {
                    let dq = (q * truth_q.inverse()).normalize();
                    out.push(ViewError {
                        distance_m: d,
                        box_yaw_deg: yaw,
                        tags_seen: seen.len(),
                        pos_err_mm: (p - truth_p).length() * 1000.0,
                        yaw_err_deg: dq.to_euler(glam::EulerRot::ZYX).0.to_degrees().abs(),
                    });
                }
            }
            frames.push(rgb);
        }
    }
    Ok(Sweep {
        errors: out,
        missed,
        frames,
        intrinsics,
    })
}

/// `kino bench perception --json`.
#[derive(Debug, Clone, Serialize)]
pub struct PerceptionBench {
    pub views: usize,
    pub views_without_a_tag: usize,
    /// Views from 1 to 2 m (the bounds), and all views.
    pub pos_err_mm: Spread,
    pub yaw_err_deg: Spread,
    pub pos_err_mm_all: Spread,
    pub yaw_err_deg_all: Spread,
    /// Detections per second on one thread at 640×480 (the rendered frames, detection and pose only).
    pub fps: f64,
    pub per_view: Vec<ViewError>,
}

pub fn bench_perception(rate_rounds: usize) -> Result<PerceptionBench> {
    let Sweep {
        errors: errs,
        missed,
        frames,
        intrinsics,
    } = sweep(&[1.0, 1.5, 2.0, 2.5], &[-45.0, -20.0, 0.0, 20.0, 45.0])?;
    let near: Vec<&ViewError> = errs.iter().filter(|e| e.distance_m <= 2.0).collect();
    let mut p: Vec<f64> = near.iter().map(|e| e.pos_err_mm).collect();
    let mut y: Vec<f64> = near.iter().map(|e| e.yaw_err_deg).collect();
    let mut pa: Vec<f64> = errs.iter().map(|e| e.pos_err_mm).collect();
    let mut ya: Vec<f64> = errs.iter().map(|e| e.yaw_err_deg).collect();
    let reg = Registry::task_box();
    let mut det = TagDetector::new(intrinsics, 1)?;
    let t0 = Instant::now();
    let mut n = 0usize;
    for _ in 0..rate_rounds.max(1) {
        for f in &frames {
            std::hint::black_box(det.detect_rgb(f, |id| reg.tag_size(id))?);
            n += 1;
        }
    }
    let fps = n as f64 / t0.elapsed().as_secs_f64();
    Ok(PerceptionBench {
        views: errs.len() + missed,
        views_without_a_tag: missed,
        pos_err_mm: Spread::of(&mut p),
        yaw_err_deg: Spread::of(&mut y),
        pos_err_mm_all: Spread::of(&mut pa),
        yaw_err_deg_all: Spread::of(&mut ya),
        fps,
        per_view: errs,
    })
}
