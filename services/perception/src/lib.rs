//! The perception process's work, without the bus: a head-camera image and the robot's configuration at that time
//! become a tag detection, the object's pose in the world (the camera placed by the robot's kinematics), and a
//! filtered track; the track becomes an [`ObjectState`] flagged as perceived, with its age.
use glam::{DMat3, DQuat, DVec3};
use ipc_schemas::{object_source, ObjectState};
use kino_perception::{
    CameraIntrinsics, ObjectTrack, PerceptionError, Registry, TagDetector, TrackConfig,
};
use kino_robot::head_camera::{HeadCamera, D435_COLOR_VFOV_DEG};
use kino_robot::{Model, ModelError};

/// What the process counts (printed at exit).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub frames: u64,
    /// Frames in which a registered tag gave the object's pose.
    pub frames_with_object: u64,
    /// Tag detections the detector refused (corrected bits, low margin, no pose) or whose id is unknown.
    pub rejected_tags: u64,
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
    pub counts: Counts,
}

impl Perceiver {
    pub fn new(track: TrackConfig) -> Result<Self, ModelError> {
        Ok(Self {
            head: HeadCamera::new(Model::g1())?,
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
            Some((name, p, q)) => {
                self.object = name;
                self.track.detected(t_s, p, q);
                self.counts.frames_with_object += 1;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// The object's state at `t_s`: the track's pose with its age, or `valid` 0 when there is none (never seen,
    /// or unseen for longer than the track holds it).
    pub fn object_state(&mut self, t_s: f64) -> ObjectState {
        let half = self
            .registry
            .half_extents(self.object)
            .unwrap_or(DVec3::ZERO);
        let mut o = ObjectState {
            object_id: self.object_id,
            source: object_source::PERCEPTION,
            half_extents: half.as_vec3().to_array(),
            ..Default::default()
        };
        if let Some(e) = self.track.estimate(t_s) {
            let q: DQuat = e.quat;
            o.valid = 1;
            o.pos = e.pos.as_vec3().to_array();
            o.quat = [q.w as f32, q.x as f32, q.y as f32, q.z as f32];
            o.age_ms = (e.age_s * 1000.0).min(u32::MAX as f64) as u32;
        }
        o
    }

    /// The track's counts (accepted, outliers, dropped).
    pub fn track_counts(&self) -> kino_perception::TrackCounts {
        self.track.counts
    }
}
