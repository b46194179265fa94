//! The robot as Foxglove sees it, in the official SDK's well-known message types (`foxglove::messages`, protobuf
//! encoded, each with its schema from the SDK): the live bridge (`kino_foxglove`) and the recorder
//! (`kino_recorder`) build the same messages here, so a recording and the live view draw alike.
//!
//! - [`RobotView`]: FK of the G1 (`kino_robot::Model`) at a root pose and joint angles → `FrameTransforms`
//!   (world → pelvis, every body in its parent, every site in its body), optionally under a frame prefix (the
//!   goal's ghost uses `goal/`);
//! - [`joint_states`], [`goal_entity`], [`object_entity`], [`target_entity`], [`path_entity`], [`raw_image`],
//!   [`log`]: the other channels;
//! - [`urdf`]: a URDF of the project's own description with primitive visuals, the robot the 3D panel's URDF
//!   layer draws on those frames;
//! - [`json_of`]: a decoded message as JSON (for `kino plot` on protobuf channels).
//!
//! Times: the bus stamps CLOCK_MONOTONIC; Foxglove shows Unix time, so [`UnixClock`] maps one to the other.

pub mod urdf;

pub use foxglove;
pub use urdf::urdf;

use foxglove::messages::{
    log::Level, ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, JointState,
    JointStates, LinePrimitive, Log, Point3, Pose, Quaternion, RawImage, SceneEntity, SceneUpdate,
    TextPrimitive, Timestamp, Vector3,
};
use foxglove::{Decode, Encode, Schema};
use glam::{DMat3, DQuat, DVec3};
use ipc_schemas::{Goal, ObjectState, NUM_JOINTS};
use kino_robot::{Kinematics, Model};

/// The world frame every entity and the robot's root live in.
pub const WORLD: &str = "world";
/// The frame prefix of the goal's ghost pose.
pub const GOAL_PREFIX: &str = "goal/";

/// The rate limit of a derived channel (the recorder's and the live view's): true, and `now_ns` noted, when
/// `1/hz` has passed since the last noted time (or none was, or the clock went back); never for `hz <= 0`.
pub fn due(last: &mut Option<u64>, now_ns: u64, hz: f64) -> bool {
    if hz <= 0.0 {
        return false;
    }
    let period = (1e9 / hz) as u64;
    match *last {
        Some(t) if now_ns >= t && now_ns - t < period => false,
        _ => {
            *last = Some(now_ns);
            true
        }
    }
}

/// A time in ns as a Foxglove timestamp.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// CLOCK_MONOTONIC → Unix time, with the offset taken once (at construction).
#[derive(Debug, Clone, Copy)]
pub struct UnixClock {
    offset_ns: i128,
}

impl UnixClock {
    pub fn now() -> Self {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i128)
            .unwrap_or(0);
        Self {
            offset_ns: unix - ipc_schemas::monotonic_ns() as i128,
        }
    }

    /// A clock that keeps times as they are (recordings keep the bus clock).
    pub fn identity() -> Self {
        Self { offset_ns: 0 }
    }

    /// The Unix time of a monotonic stamp, ns.
    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (monotonic_ns as i128 + self.offset_ns).max(0) as u64
    }
}

/// The schema the SDK declares for a message type.
pub fn schema_of<T: Encode>() -> Schema {
    T::get_schema().expect("every well-known Foxglove message type has a schema")
}

/// Encodes `m` into `buf` (cleared first).
pub fn encode<T: Encode>(m: &T, buf: &mut Vec<u8>) {
    buf.clear();
    if let Some(n) = m.encoded_len() {
        buf.reserve(n);
    }
    // A Vec grows as needed, so protobuf encoding into it cannot run out of room.
    let _ = m.encode(buf);
}

fn v3(v: DVec3) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn q4(q: DQuat) -> Quaternion {
    Quaternion {
        x: q.x,
        y: q.y,
        z: q.z,
        w: q.w,
    }
}

fn vec_f32(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// A bus quaternion (w, x, y, z) as glam's, identity when it is not usable.
pub fn quat_wxyz(q: [f32; 4]) -> DQuat {
    let q = DQuat::from_xyzw(q[1] as f64, q[2] as f64, q[3] as f64, q[0] as f64);
    if q.is_finite() && q.length() > 1e-9 {
        q.normalize()
    } else {
        DQuat::IDENTITY
    }
}

fn pose(p: DVec3, q: DQuat) -> Option<Pose> {
    Some(Pose {
        position: Some(v3(p)),
        orientation: Some(q4(q)),
    })
}

fn color(c: [f64; 4]) -> Option<Color> {
    Some(Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    })
}

/// The transform of `child` in `parent`'s frame from both world poses.
pub fn relative(
    parent_pos: DVec3,
    parent_rot: DMat3,
    child_pos: DVec3,
    child_rot: DMat3,
) -> (DVec3, DQuat) {
    let inv = parent_rot.transpose();
    (
        inv * (child_pos - parent_pos),
        DQuat::from_mat3(&(inv * child_rot)).normalize(),
    )
}

/// FK of the robot into frame transforms. Frame names (with the prefix) are built once.
pub struct RobotView {
    model: Model,
    kin: Kinematics,
    qpos: Vec<f64>,
    body_frames: Vec<String>,
    site_frames: Vec<String>,
}

impl RobotView {
    /// The shipped G1 model, its frames named `<prefix><body>`.
    pub fn g1(prefix: &str) -> Self {
        Self::new(Model::g1(), prefix)
    }

    pub fn new(model: Model, prefix: &str) -> Self {
        let kin = model.kinematics();
        let qpos = model.qpos_zero();
        let body_frames = model
            .bodies
            .iter()
            .map(|b| format!("{prefix}{}", b.name))
            .collect();
        let site_frames = model
            .sites
            .iter()
            .map(|s| format!("{prefix}{}", s.name))
            .collect();
        Self {
            model,
            kin,
            qpos,
            body_frames,
            site_frames,
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Transforms at this pose: world → root from `root_pos` / `root_quat` (w x y z; identity when unusable),
    /// then every body in its parent and every site in its body. `None` when the position or a joint angle is
    /// not finite (nothing can be drawn).
    pub fn transforms(
        &mut self,
        root_pos: [f32; 3],
        root_quat: [f32; 4],
        q: &[f32; NUM_JOINTS],
        stamp: Timestamp,
    ) -> Option<FrameTransforms> {
        if !root_pos.iter().chain(q.iter()).all(|v| v.is_finite()) {
            return None;
        }
        for (dst, v) in self.qpos.iter_mut().zip(root_pos) {
            *dst = v as f64;
        }
        let r = quat_wxyz(root_quat);
        self.qpos[3..7].copy_from_slice(&[r.w, r.x, r.y, r.z]);
        for (i, v) in q.iter().enumerate() {
            self.qpos[7 + i] = *v as f64;
        }
        self.model.forward(&self.qpos, &mut self.kin);
        let (m, k) = (&self.model, &self.kin);
        let mut transforms = Vec::with_capacity(m.bodies.len() + m.sites.len());
        let mut push = |parent: &str, child: &str, t: DVec3, q: DQuat| {
            transforms.push(FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: parent.to_string(),
                child_frame_id: child.to_string(),
                translation: Some(v3(t)),
                rotation: Some(q4(q)),
            })
        };
        for (i, b) in m.bodies.iter().enumerate() {
            let (pos, rot) = (k.body_pos[i], k.body_rot[i]);
            match b.parent {
                Some(p) => {
                    let (t, q) = relative(k.body_pos[p], k.body_rot[p], pos, rot);
                    push(&self.body_frames[p], &self.body_frames[i], t, q);
                }
                None => push(
                    WORLD,
                    &self.body_frames[i],
                    pos,
                    DQuat::from_mat3(&rot).normalize(),
                ),
            }
        }
        for (i, s) in m.sites.iter().enumerate() {
            let b = s.body;
            let (t, q) = relative(k.body_pos[b], k.body_rot[b], k.site_pos[i], k.site_rot[i]);
            push(&self.body_frames[b], &self.site_frames[i], t, q);
        }
        Some(FrameTransforms { transforms })
    }
}

/// Joint states in SDK order, named as the joint table (and the URDF) names them.
pub fn joint_states(
    q: &[f32; NUM_JOINTS],
    dq: &[f32; NUM_JOINTS],
    tau: &[f32; NUM_JOINTS],
    stamp: Timestamp,
) -> JointStates {
    let names = kino_robot::joint_names();
    JointStates {
        timestamp: Some(stamp),
        joints: (0..NUM_JOINTS)
            .map(|i| JointState {
                name: names[i].to_string(),
                position: Some(q[i] as f64),
                velocity: Some(dq[i] as f64),
                acceleration: None,
                effort: Some(tau[i] as f64),
            })
            .collect(),
    }
}

fn entity(id: &str, stamp: Timestamp) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp),
        frame_id: WORLD.into(),
        id: id.into(),
        ..Default::default()
    }
}

fn arrow(p: DVec3, q: DQuat, length: f64, rgba: [f64; 4]) -> ArrowPrimitive {
    ArrowPrimitive {
        pose: pose(p, q),
        shaft_length: length * 0.75,
        shaft_diameter: length * 0.06,
        head_length: length * 0.25,
        head_diameter: length * 0.15,
        color: color(rgba),
    }
}

fn text(p: DVec3, s: String) -> TextPrimitive {
    TextPrimitive {
        pose: pose(p, DQuat::IDENTITY),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: color([1.0, 1.0, 1.0, 1.0]),
        text: s,
    }
}

fn cube(p: DVec3, q: DQuat, size: DVec3, rgba: [f64; 4]) -> CubePrimitive {
    CubePrimitive {
        pose: pose(p, q),
        size: Some(v3(size)),
        color: color(rgba),
    }
}

const GOAL_GREEN: [f64; 4] = [0.2, 0.9, 0.2, 1.0];

/// The current goal: an arrow at its root pose, its id and kind as text, and the object's goal pose as a
/// translucent cube when the keyframe holds one (the whole-body ghost is the `goal/` frame tree).
pub fn goal_entity(g: &Goal, object_half: Option<[f32; 3]>, stamp: Timestamp) -> SceneEntity {
    let root = vec_f32(g.root_pos);
    let mut e = entity("goal", stamp);
    e.arrows
        .push(arrow(root, quat_wxyz(g.root_quat), 0.4, GOAL_GREEN));
    if g.has_object != 0 {
        let size = object_half.map_or(DVec3::splat(0.1), |h| vec_f32(h) * 2.0);
        e.cubes.push(cube(
            vec_f32(g.object_pos),
            quat_wxyz(g.object_quat),
            size,
            [0.2, 0.9, 0.2, 0.35],
        ));
    }
    let kind = match g.kind {
        ipc_schemas::goal_kind::LOCOMOTION => "locomotion",
        _ => "keyframe",
    };
    let label = if g.library_index == u32::MAX {
        format!("goal {} ({kind})", g.goal_id)
    } else {
        format!("goal {} ({kind} {})", g.goal_id, g.library_index)
    };
    e.texts.push(text(root + DVec3::Z * 0.5, label));
    e
}

/// The object as observed: a cube of its half-extents, grey when not observed, orange when free, red when held.
pub fn object_entity(o: &ObjectState, stamp: Timestamp) -> SceneEntity {
    let rgba = match (o.valid != 0, o.attached != 0) {
        (false, _) => [0.5, 0.5, 0.5, 0.3],
        (true, false) => [0.9, 0.6, 0.1, 0.9],
        (true, true) => [0.9, 0.2, 0.2, 0.9],
    };
    let p = vec_f32(o.pos);
    let mut e = entity("object", stamp);
    e.cubes.push(cube(
        p,
        quat_wxyz(o.quat),
        vec_f32(o.half_extents) * 2.0,
        rgba,
    ));
    e.texts
        .push(text(p + DVec3::Z * 0.3, format!("object {}", o.object_id)));
    e
}

/// The placement target: a flat square on the floor and a label.
pub fn target_entity(xy: [f64; 2], stamp: Timestamp) -> SceneEntity {
    let p = DVec3::new(xy[0], xy[1], 0.005);
    let mut e = entity("target", stamp);
    e.cubes.push(cube(
        p,
        DQuat::IDENTITY,
        DVec3::new(0.3, 0.3, 0.01),
        [0.2, 0.5, 1.0, 0.6],
    ));
    e.texts.push(text(p + DVec3::Z * 0.2, "target".into()));
    e
}

/// The planned path as the greedy goals the executive sent so far (x, y, yaw each): a line through them and an
/// arrow at each.
pub fn path_entity(goals: &[[f32; 3]], stamp: Timestamp) -> SceneEntity {
    let mut e = entity("path", stamp);
    let at = |g: &[f32; 3]| DVec3::new(g[0] as f64, g[1] as f64, 0.02);
    if goals.len() > 1 {
        e.lines.push(LinePrimitive {
            r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
            pose: pose(DVec3::ZERO, DQuat::IDENTITY),
            thickness: 0.02,
            scale_invariant: false,
            points: goals
                .iter()
                .map(|g| {
                    let p = at(g);
                    Point3 {
                        x: p.x,
                        y: p.y,
                        z: p.z,
                    }
                })
                .collect(),
            color: color([0.3, 0.8, 1.0, 0.9]),
            ..Default::default()
        });
    }
    for g in goals {
        e.arrows.push(arrow(
            at(g),
            DQuat::from_rotation_z(g[2] as f64),
            0.25,
            [0.3, 0.8, 1.0, 1.0],
        ));
    }
    e
}

/// A scene update replacing the given entities (same id = replaced in the panel).
pub fn scene_update(entities: Vec<SceneEntity>) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// An RGB8 image.
pub fn raw_image(
    stamp: Timestamp,
    frame_id: &str,
    width: u32,
    height: u32,
    rgb: &[u8],
) -> RawImage {
    RawImage {
        timestamp: Some(stamp),
        frame_id: frame_id.into(),
        width,
        height,
        encoding: "rgb8".into(),
        step: width * 3,
        data: foxglove::bytes::Bytes::copy_from_slice(rgb),
    }
}

/// Log levels of [`log`].
pub use foxglove::messages::log::Level as LogLevel;

/// A log line shown in the Log panel under `name`.
pub fn log(stamp: Timestamp, level: Level, name: &str, message: String) -> Log {
    Log {
        timestamp: Some(stamp),
        level: level as i32,
        message,
        name: name.into(),
        ..Default::default()
    }
}

fn json<T: Decode + serde::Serialize>(data: &[u8]) -> Option<serde_json::Value> {
    serde_json::to_value(T::decode(data).ok()?).ok()
}

/// A message of one of the well-known schemas this crate writes, decoded and turned into JSON (field names as
/// in the schema); `None` for other schemas or undecodable bytes.
pub fn json_of(schema_name: &str, data: &[u8]) -> Option<serde_json::Value> {
    match schema_name {
        "foxglove.FrameTransforms" => json::<FrameTransforms>(data),
        "foxglove.SceneUpdate" => json::<SceneUpdate>(data),
        "foxglove.JointStates" => json::<JointStates>(data),
        "foxglove.RawImage" => json::<RawImage>(data),
        "foxglove.Log" => json::<Log>(data),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_derived_channel_is_due_once_per_period_again_after_the_clock_goes_back_and_never_at_zero_rate(
    ) {
        let mut last = None;
        let ms = 1_000_000;
        let fired: Vec<u64> = (0..100u64)
            .map(|k| k * ms)
            .filter(|&t| due(&mut last, t, 20.0))
            .collect();
        assert_eq!(fired, [0, 50 * ms]);
        assert!(
            due(&mut last, 10 * ms, 20.0),
            "a clock that went back starts over"
        );
        assert!(!(0..10).any(|k| due(&mut None, k, 0.0)));
    }

    #[test]
    fn relative_transform_composes_back_to_the_child_world_pose() {
        let pr = DMat3::from_rotation_z(0.7) * DMat3::from_rotation_x(-0.3);
        let pp = DVec3::new(0.5, -1.0, 0.8);
        let cr = pr * DMat3::from_rotation_y(1.1);
        let cp = pp + pr * DVec3::new(0.1, 0.2, -0.3);
        let (t, q) = relative(pp, pr, cp, cr);
        assert!((pp + pr * t - cp).length() < 1e-12);
        assert!((DMat3::from_quat(q) - DMat3::from_rotation_y(1.1)).abs_diff_eq(DMat3::ZERO, 1e-12));
    }

    #[test]
    fn the_transform_chain_from_world_to_a_sole_site_is_the_models_fk() {
        let mut view = RobotView::g1("");
        let mut q = [0.0f32; NUM_JOINTS];
        q[3] = 0.8; // left knee
        q[0] = -0.4;
        let tfs = view
            .transforms([0.3, -0.2, 0.75], [0.98, 0.0, 0.0, 0.199], &q, timestamp(5))
            .unwrap();
        let model = view.model().clone();
        assert_eq!(tfs.transforms.len(), model.bodies.len() + model.sites.len());
        // Compose the chain world → … → left_foot from the messages and compare with FK.
        let by_child: std::collections::HashMap<&str, &FrameTransform> = tfs
            .transforms
            .iter()
            .map(|t| (t.child_frame_id.as_str(), t))
            .collect();
        let site = model
            .site("left_foot")
            .expect("the G1 has a left_foot site");
        let mut frame = "left_foot";
        let (mut p, mut r) = (DVec3::ZERO, DQuat::IDENTITY);
        while frame != WORLD {
            let t = by_child[frame];
            let tr = t.translation.unwrap();
            let ro = t.rotation.unwrap();
            let q = DQuat::from_xyzw(ro.x, ro.y, ro.z, ro.w);
            p = DVec3::new(tr.x, tr.y, tr.z) + q * p;
            r = q * r;
            frame = &t.parent_frame_id;
        }
        let mut kin = model.kinematics();
        let mut qpos = model.qpos_zero();
        qpos[..7].copy_from_slice(&[0.3, -0.2, 0.75, 0.98, 0.0, 0.0, 0.199]);
        for (i, v) in q.iter().enumerate() {
            qpos[7 + i] = *v as f64;
        }
        model.forward(&qpos, &mut kin);
        assert!(
            (p - kin.site_pos[site]).length() < 1e-5,
            "{p} vs {}",
            kin.site_pos[site]
        );
        assert!((DMat3::from_quat(r) - kin.site_rot[site]).abs_diff_eq(DMat3::ZERO, 1e-5));
        let mut nan = q;
        nan[5] = f32::NAN;
        assert!(view
            .transforms([0.0; 3], [1.0, 0.0, 0.0, 0.0], &nan, timestamp(0))
            .is_none());
    }

    #[test]
    fn a_prefixed_view_names_every_frame_under_its_prefix_and_keeps_the_world() {
        let mut view = RobotView::g1(GOAL_PREFIX);
        let tfs = view
            .transforms(
                [0.0; 3],
                [1.0, 0.0, 0.0, 0.0],
                &[0.0; NUM_JOINTS],
                timestamp(0),
            )
            .unwrap();
        assert_eq!(tfs.transforms[0].parent_frame_id, WORLD);
        assert!(tfs
            .transforms
            .iter()
            .all(|t| t.child_frame_id.starts_with(GOAL_PREFIX)
                && (t.parent_frame_id == WORLD || t.parent_frame_id.starts_with(GOAL_PREFIX))));
    }

    #[test]
    fn encoded_messages_decode_back_and_read_as_json_with_schema_field_names() {
        let g = Goal {
            goal_id: 7,
            root_pos: [1.0, 2.0, 0.75],
            root_quat: [1.0, 0.0, 0.0, 0.0],
            has_object: 1,
            library_index: 3,
            ..Default::default()
        };
        let up = scene_update(vec![goal_entity(
            &g,
            Some([0.2, 0.2, 0.2]),
            timestamp(3_500_000_000),
        )]);
        let mut buf = Vec::new();
        encode(&up, &mut buf);
        let v = json_of("foxglove.SceneUpdate", &buf).unwrap();
        assert_eq!(v["entities"][0]["texts"][0]["text"], "goal 7 (keyframe 3)");
        assert_eq!(
            v["entities"][0]["cubes"][0]["size"]["x"],
            0.4000000059604645
        );
        assert_eq!(v["entities"][0]["timestamp"]["sec"], 3);
        assert_eq!(v["entities"][0]["timestamp"]["nsec"], 500_000_000);
        assert_eq!(schema_of::<SceneUpdate>().name, "foxglove.SceneUpdate");
        assert_eq!(schema_of::<SceneUpdate>().encoding, "protobuf");
        let img = raw_image(timestamp(1), "camera", 2, 1, &[1, 2, 3, 4, 5, 6]);
        encode(&img, &mut buf);
        let back = RawImage::decode(&buf[..]).unwrap();
        assert_eq!((back.width, back.height, back.step), (2, 1, 6));
        assert_eq!(&back.data[..], &[1, 2, 3, 4, 5, 6]);
        assert!(json_of("kino.Unknown", &buf).is_none());
    }

    #[test]
    fn the_unix_clock_shifts_monotonic_stamps_by_one_offset() {
        let c = UnixClock::now();
        let now = ipc_schemas::monotonic_ns();
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        assert!(c.unix_ns(now).abs_diff(unix) < 1_000_000_000);
        assert_eq!(c.unix_ns(now + 5) - c.unix_ns(now), 5);
        assert_eq!(UnixClock::identity().unix_ns(42), 42);
    }
}
