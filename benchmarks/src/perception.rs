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

/// `kino bench perception --recording FILE`: the object's pose the runtime used against the simulator's truth, from
/// a recorded run. A run recorded with perception in the loop carries both (`/object_state` from perception,
/// `/object_truth` from the simulator): its perceived poses are compared as they were published (`online`). A run
/// recorded without perception has the truth on `/object_state`: the perception pipeline is run offline on its
/// head-camera images and robot states, in recorded order (`offline`). Poses reported while the hands held the
/// object are counted apart.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingEval {
    pub mode: &'static str,
    /// Perceived object states (online), or head-camera frames with a robot state before them (offline).
    pub samples: usize,
    /// Of those, with the object reported (seen, held with its age, or carried by the hands).
    pub reported: usize,
    /// Of those, held by the hands.
    pub held: usize,
    /// Reported poses compared with a truth at the same time.
    pub compared: usize,
    /// Error against the truth while not held, and while held.
    pub pos_err_mm: Spread,
    /// Rotation error (the angle of the relative rotation: a box on its side has no meaningful yaw).
    pub rot_err_deg: Spread,
    pub held_pos_err_mm: Spread,
    pub held_rot_err_deg: Spread,
    /// Age of the reported poses (time since the image that last saw the object), ms.
    pub age_ms: Spread,
}

#[derive(Default)]
struct Errors {
    pos: Vec<f64>,
    rot: Vec<f64>,
    held_pos: Vec<f64>,
    held_rot: Vec<f64>,
    age: Vec<f64>,
    reported: usize,
    held: usize,
    compared: usize,
}

impl Errors {
    fn add(&mut self, o: &ipc_schemas::ObjectState, truth: Option<&ipc_schemas::ObjectState>) {
        if o.valid == 0 {
            return;
        }
        self.reported += 1;
        self.held += usize::from(o.attached != 0);
        self.age.push(f64::from(o.age_ms));
        let Some(tr) = truth.filter(|t| t.valid != 0) else {
            return;
        };
        self.compared += 1;
        let quat =
            |q: [f32; 4]| DQuat::from_xyzw(q[1] as f64, q[2] as f64, q[3] as f64, q[0] as f64);
        let d = (DVec3::from(o.pos.map(f64::from)) - DVec3::from(tr.pos.map(f64::from))).length();
        let a = quat(o.quat).angle_between(quat(tr.quat)).to_degrees();
        if o.attached != 0 {
            self.held_pos.push(d * 1000.0);
            self.held_rot.push(a);
        } else {
            self.pos.push(d * 1000.0);
            self.rot.push(a);
        }
    }

    fn report(mut self, mode: &'static str, samples: usize) -> RecordingEval {
        RecordingEval {
            mode,
            samples,
            reported: self.reported,
            held: self.held,
            compared: self.compared,
            pos_err_mm: Spread::of(&mut self.pos),
            rot_err_deg: Spread::of(&mut self.rot),
            held_pos_err_mm: Spread::of(&mut self.held_pos),
            held_rot_err_deg: Spread::of(&mut self.held_rot),
            age_ms: Spread::of(&mut self.age),
        }
    }
}

pub fn on_recording(path: &std::path::Path, images_topic: &str) -> Result<RecordingEval> {
    use ipc_schemas::{object_source, Topic};
    use kino_recorder::read::{bus_messages, images};
    use kino_recorder::sink::Sample;
    let msgs = bus_messages(
        path,
        Some(&[Topic::RobotState, Topic::ObjectState, Topic::ObjectTruth]),
    )?;
    let mut e = Errors::default();
    if msgs
        .iter()
        .any(|m| matches!(m.sample, Sample::ObjectTruth(_)))
    {
        let (mut truth, mut n) = (None, 0usize);
        for m in &msgs {
            match &m.sample {
                Sample::ObjectTruth(t) => truth = Some(*t),
                Sample::ObjectState(o) if o.source == object_source::PERCEPTION => {
                    n += 1;
                    e.add(o, truth.as_ref());
                }
                _ => {}
            }
        }
        return Ok(e.report("online", n));
    }
    let imgs = images(path, images_topic)?;
    let mut p = kino_perception_service::Perceiver::new(kino_perception::TrackConfig::default())
        .context("the head camera of the robot description")?;
    let (mut i, mut state, mut truth) = (0usize, None, None);
    let mut qpos = [0.0f64; 36];
    let mut n = 0usize;
    for img in &imgs {
        while i < msgs.len() && msgs[i].log_time <= img.log_time {
            match &msgs[i].sample {
                Sample::RobotState(s) => state = Some(*s),
                Sample::ObjectState(o) if o.source == object_source::SIMULATOR => truth = Some(*o),
                _ => {}
            }
            i += 1;
        }
        let Some(s) = state else { continue };
        if !kino_perception_service::qpos_of(&s, &mut qpos) {
            continue;
        }
        let t = img.log_time as f64 * 1e-9;
        n += 1;
        // A frame the detector refuses (corrupt, wrong size) counts as a frame without a detection.
        let _ = p.frame(t, img.width, img.height, &img.rgb, &qpos);
        let o = p.object_state(t, Some(&qpos));
        e.add(&o, truth.as_ref());
    }
    Ok(e.report("offline", n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_schemas::ObjectState;

    fn state(pos: [f32; 3], yaw: f32, attached: u8) -> ObjectState {
        ObjectState {
            pos,
            quat: [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()],
            valid: 1,
            attached,
            age_ms: 100,
            ..Default::default()
        }
    }

    #[test]
    fn reported_poses_are_compared_with_the_truth_apart_for_held_ones_and_invalid_ones_are_not_counted(
    ) {
        let mut e = Errors::default();
        let truth = state([1.0, 0.0, 0.2], 0.0, 0);
        e.add(&state([1.01, 0.0, 0.2], 0.1, 0), Some(&truth));
        e.add(&state([1.0, 0.0, 0.25], 0.0, 1), Some(&truth));
        e.add(&state([1.0, 0.0, 0.2], 0.0, 0), None);
        e.add(&ObjectState::default(), Some(&truth));
        let r = e.report("online", 4);
        assert_eq!((r.samples, r.reported, r.held, r.compared), (4, 3, 1, 2));
        assert!((r.pos_err_mm.max - 10.0).abs() < 1e-3, "{:?}", r.pos_err_mm);
        assert!((r.rot_err_deg.max - 0.1f64.to_degrees()).abs() < 1e-3);
        assert!((r.held_pos_err_mm.max - 50.0).abs() < 1e-3);
    }
}
