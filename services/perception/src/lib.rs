//! The perception process's work, without the bus: a head-camera image and the robot's configuration at that time
//! become a tag detection, the object's pose in the world (the camera placed by the robot's kinematics), and a
//! filtered track; the track becomes an [`ObjectState`] flagged as perceived, with its age.
use glam::{DMat3, DQuat, DVec3};
use ipc_schemas::{object_contact, object_source, ObjectState};
use kino_perception::hold::{grip, lowest_corner_z};
use kino_perception::{
    CameraIntrinsics, HandHold, HoldConfig, ObjectTrack, PerceptionError, Registry, TagDetector,
    TrackConfig,
};
use kino_robot::head_camera::{HeadCamera, D435_COLOR_VFOV_DEG};
use kino_robot::{Frame, Kinematics, Model, ModelError};

pub mod mocap;

/// What the process counts (printed at exit).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub frames: u64,
    /// Frames in which a registered tag gave the object's pose.
    pub frames_with_object: u64,
    /// Tag detections the detector refused (corrected bits, low margin, no pose) or whose id is unknown.
    pub rejected_tags: u64,
    /// Object poses refused because the object would be inside the floor ([`inside_floor`]).
    pub inside_floor: u64,
}

/// An object pose this far into the floor (its lowest corner below z = 0) is refused, m: several times the
/// detector's error (p99 under 20 mm at 1–2 m, `kino bench perception`).
pub const FLOOR_TOL_M: f64 = 0.05;

/// Whether the object at this pose would be inside the floor: its lowest corner more than [`FLOOR_TOL_M`] below
/// z = 0 (the world frame's floor, where the feet stand). A tag seen at a grazing angle can give the mirror
/// solution of its planar pose; for the box 1.27 m away at the start of trial 38 of seed 1, every frame for 1.5 s
/// gave one 0.4 m off, turned 126° and on its side with its centre 4 cm under the floor, the track confirmed it, and
/// the approach planned from it stood the robot 34° off the box's face (it fell in the crouch).
pub fn inside_floor(pos: DVec3, quat: DQuat, half: DVec3) -> bool {
    lowest_corner_z(pos, quat, half) < -FLOOR_TOL_M
}

pub struct Perceiver {
    head: HeadCamera,
    registry: Registry,
    /// Made for the first frame's size, again if the size changes.
    detector: Option<TagDetector>,
    track: ObjectTrack,
    object_id: u32,
    /// The registry's name of the object the track follows (its half extents go out with its pose).
    object: &'static str,
    unknown_tags: u64,
    /// The robot's kinematics for the palms (the hands that hold the object).
    model: Model,
    kin: Kinematics,
    palms: [Frame; 2],
    hold: HandHold,
    /// Where the poses come from ([`object_source`]): the head camera, or a mocap bridge.
    source: u8,
    pub counts: Counts,
}

/// The palms (left, right) and the heading (pelvis yaw) of a configuration.
fn palms_and_heading(
    model: &Model,
    kin: &mut Kinematics,
    palms: [Frame; 2],
    qpos: &[f64],
) -> ([DVec3; 2], f64) {
    model.forward(qpos, kin);
    let p = palms.map(|f| model.frame_pose(kin, f).0);
    (
        p,
        ipc_schemas::geom::quat_yaw(&[qpos[3], qpos[4], qpos[5], qpos[6]]),
    )
}

/// The configuration a robot state reports (root position, root quaternion w x y z, joints in SDK order) into
/// `qpos`; false when a value is not finite (then `qpos` must not be used).
pub fn qpos_of(s: &ipc_schemas::RobotState, qpos: &mut [f64; 36]) -> bool {
    for (v, x) in qpos
        .iter_mut()
        .zip(s.root_pos.iter().chain(&s.root_quat).chain(&s.q))
    {
        *v = f64::from(*x);
    }
    qpos.iter().all(|v| v.is_finite())
}

impl Perceiver {
    pub fn new(track: TrackConfig) -> Result<Self, ModelError> {
        let model = Model::g1();
        let kin = model.kinematics();
        let palms = [model.frame("left_palm")?, model.frame("right_palm")?];
        Ok(Self {
            head: HeadCamera::new(Model::g1())?,
            model,
            kin,
            palms,
            hold: HandHold::new(HoldConfig::default()),
            source: object_source::PERCEPTION,
            registry: Registry::task_box(),
            detector: None,
            track: ObjectTrack::new(track),
            object_id: 0,
            object: "box",
            unknown_tags: 0,
            counts: Counts::default(),
        })
    }

    /// The head camera's intrinsics for a frame size: the D435 colour stream's vertical field, centred.
    pub fn intrinsics(width: usize, height: usize) -> CameraIntrinsics {
        CameraIntrinsics::from_fovy(width, height, D435_COLOR_VFOV_DEG)
    }

    /// One RGB8 frame taken at `t_s` (s, any monotonic clock) while the robot was at `qpos` (root position, root
    /// quaternion w x y z, joints in SDK order). True when the object's pose was seen in it.
    pub fn frame(
        &mut self,
        t_s: f64,
        width: usize,
        height: usize,
        rgb: &[u8],
        qpos: &[f64],
    ) -> Result<bool, PerceptionError> {
        self.counts.frames += 1;
        let fits = self
            .detector
            .as_ref()
            .is_some_and(|d| d.intrinsics().width == width && d.intrinsics().height == height);
        if !fits {
            self.detector = Some(TagDetector::new(Self::intrinsics(width, height), 1)?);
        }
        let Some(det) = self.detector.as_mut() else {
            return Ok(false);
        };
        let reg = &self.registry;
        let sightings = det.detect_rgb(rgb, |id| reg.tag_size(id))?;
        self.unknown_tags += sightings
            .iter()
            .filter(|s| reg.mount(s.id).is_none())
            .count() as u64;
        self.counts.rejected_tags = det.rejected + self.unknown_tags;
        let (cam_r, cam_p): (DMat3, DVec3) = self.head.optical_pose(qpos);
        match reg.best_object_pose(&sightings, cam_r, cam_p) {
            Some((name, p, q))
                if inside_floor(p, q, reg.half_extents(name).unwrap_or(DVec3::ZERO)) =>
            {
                self.counts.inside_floor += 1;
                Ok(false)
            }
            Some((name, p, q)) => {
                self.object = name;
                self.counts.frames_with_object += 1;
                self.sighting(t_s, p, q, Some(qpos));
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// One pose of the object seen at `t_s` (a tag detection, or a mocap pose) with the robot at `qpos` then: into
    /// the track, and — accepted — into the hands' hold (where the object is relative to the palms).
    fn sighting(&mut self, t_s: f64, p: DVec3, q: DQuat, qpos: Option<&[f64]>) {
        self.track.detected(t_s, p, q);
        let (Some(qpos), Some(e)) = (qpos, self.track.estimate(t_s).filter(|e| e.age_s == 0.0))
        else {
            return;
        };
        let half = self.half();
        let (palms, yaw) = palms_and_heading(&self.model, &mut self.kin, self.palms, qpos);
        self.hold.update(palms, yaw, half, Some((e.pos, e.quat)));
    }

    /// A pose from the mocap bridge, received at `t_s` with the robot at `qpos` (its latest state). From then on
    /// the object state says its source is motion capture. Refused for an object the registry does not know.
    pub fn mocap(&mut self, t_s: f64, pose: &mocap::MocapPose, qpos: Option<&[f64]>) -> bool {
        let Some(&(name, _)) = self
            .registry
            .objects
            .iter()
            .find(|(n, _)| *n == pose.object)
        else {
            return false;
        };
        self.object = name;
        self.source = object_source::MOCAP;
        self.sighting(t_s, pose.pos, pose.quat, qpos);
        true
    }

    /// Whether the registry knows an object of this name.
    pub fn knows(&self, object: &str) -> bool {
        self.registry.half_extents(object).is_some()
    }

    fn half(&self) -> DVec3 {
        self.registry
            .half_extents(self.object)
            .unwrap_or(DVec3::ZERO)
    }

    /// The object's state at `t_s` with the robot at `qpos` (its latest state; `None` before the first): the
    /// track's pose with its age, or `valid` 0 when there is none (never seen, or unseen for longer than the track
    /// holds it). While the hands grip the object (both palms on opposite faces) it is reported at the pose the
    /// hands carry it to, with the age of the last image that saw it, and held (`attached`) once off the floor.
    pub fn object_state(&mut self, t_s: f64, qpos: Option<&[f64]>) -> ObjectState {
        let half = self.half();
        let mut o = ObjectState {
            object_id: self.object_id,
            source: self.source,
            half_extents: half.as_vec3().to_array(),
            ..Default::default()
        };
        let mut palms = None;
        let mut carried = None;
        if let Some(q) = qpos {
            let (p, yaw) = palms_and_heading(&self.model, &mut self.kin, self.palms, q);
            palms = Some(p);
            // Hands that close on the object hide it: the grip is judged on its last known pose too.
            if !self.hold.held() {
                if let Some(e) = self.track.estimate(t_s) {
                    self.hold.try_grip(p, yaw, half, (e.pos, e.quat));
                }
            }
            carried = self.hold.update(p, yaw, half, None);
            if let Some((pos, quat)) = carried {
                self.track.move_to(pos, quat);
            }
            if let Some((pos, quat)) = self.hold.take_released() {
                self.track.place(t_s, pos, quat);
            }
        }
        let pose = match carried {
            Some((pos, quat)) => Some((pos, quat, t_s - self.track.last_seen_s())),
            None => self.track.estimate(t_s).map(|e| (e.pos, e.quat, e.age_s)),
        };
        if let Some((pos, q, age_s)) = pose {
            o.valid = 1;
            o.pos = pos.as_vec3().to_array();
            o.quat = [q.w as f32, q.x as f32, q.y as f32, q.z as f32];
            o.age_ms = (age_s.max(0.0) * 1000.0).min(u32::MAX as f64) as u32;
            o.attached = carried.is_some_and(|c| self.hold.lifted(half, c)) as u8;
            // What touches it, as far as the geometry tells: the palms on its faces, the floor under it.
            if let Some(p) = palms {
                let g = grip(&self.hold.cfg, pos, q, half, p);
                o.contacts = if g.left_on_face {
                    object_contact::LEFT_HAND
                } else {
                    0
                } | if g.right_on_face {
                    object_contact::RIGHT_HAND
                } else {
                    0
                };
            }
            if lowest_corner_z(pos, q, half) < self.hold.cfg.off_floor_m {
                o.contacts |= object_contact::ENVIRONMENT;
            }
        }
        o
    }

    /// The hands' hold counts (grips recognised, releases).
    pub fn hold_counts(&self) -> kino_perception::HoldCounts {
        self.hold.counts
    }

    /// The track's counts (accepted, outliers, dropped).
    pub fn track_counts(&self) -> kino_perception::TrackCounts {
        self.track.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn half() -> DVec3 {
        Registry::task_box()
            .half_extents("box")
            .expect("the task box")
    }

    #[test]
    fn the_mirror_pose_of_trial_38_is_inside_the_floor_and_the_true_one_is_not() {
        // As perception reported them (kino eval --sim mujoco --perception --first 38 --trials 1, the recording).
        let mirror = DQuat::from_xyzw(0.011, 0.717, 0.377, 0.587);
        assert!(inside_floor(
            DVec3::new(0.862, 0.712, -0.043),
            mirror,
            half()
        ));
        let upright = DQuat::IDENTITY;
        assert!(!inside_floor(
            DVec3::new(1.126, 0.581, 0.204),
            upright,
            half()
        ));
        // Detection noise of a few centimetres is no reason to refuse.
        assert!(!inside_floor(
            DVec3::new(1.126, 0.581, 0.175),
            upright,
            half()
        ));
    }

    #[test]
    fn a_box_on_its_side_or_in_the_air_is_not_inside_the_floor() {
        let h = half();
        let on_side = DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2);
        assert!(!inside_floor(DVec3::new(1.0, 0.0, h.y), on_side, h));
        let tilted = DQuat::from_rotation_y(0.3);
        assert!(!inside_floor(DVec3::new(0.5, 0.0, 0.6), tilted, h));
        assert!(inside_floor(DVec3::new(1.0, 0.0, 0.1), DQuat::IDENTITY, h));
    }
}
