//! The bus vocabulary of KINO-RT: every message is `#[repr(C)]`, fixed size and plain data, so it travels through
//! iceoryx2 shared memory without serialisation. No logic lives here beyond constructors and name building.
//!
//! Conventions (DESIGN §3): SI units, angles in radians, quaternions **w, x, y, z**, world frame z-up, joint arrays in
//! Unitree SDK order (29 joints: left leg 0–5, right leg 6–11, waist 12–14, left arm 15–21, right arm 22–28).
//! Every message starts with a [`Header`] (sequence number, CLOCK_MONOTONIC timestamp in ns, source id).
//!
//! Service names carry [`SCHEMA_VERSION`] and the iceoryx2 type name of each payload carries it as well, so a binary
//! built against another layout either does not find the service or is refused by iceoryx2's type check.

use iceoryx2::prelude::*;

/// Bumped whenever any message layout changes. Part of every service name and type name.
pub const SCHEMA_VERSION: u32 = 2;

/// Number of actuated joints of the 29-DoF G1 (SDK order).
pub const NUM_JOINTS: usize = 29;

pub mod geom;
pub mod planner;

pub use geom::Pose2;
pub use planner::{GoalErrors, PlannerContext};

/// A u32 code carried on the wire, also spelt as an enum: `TryFrom<u32>` (the code of an unknown value comes back
/// as the error), `name()`, and a module of `u32` constants for the message fields, all from one list.
macro_rules! wire_enum {
    (
        $(#[$meta:meta])* $vis:vis enum $name:ident in $module:ident {
            $($(#[$vmeta:meta])* $variant:ident = $value:literal, $konst:ident, $text:literal;)+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        $vis enum $name {
            $($(#[$vmeta])* $variant = $value,)+
        }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The name used in logs and reports.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl TryFrom<u32> for $name {
            type Error = u32;
            fn try_from(v: u32) -> Result<Self, u32> {
                match v {
                    $($value => Ok($name::$variant),)+
                    other => Err(other),
                }
            }
        }

        impl From<$name> for u32 {
            fn from(v: $name) -> u32 {
                v as u32
            }
        }

        #[doc = concat!("The codes of [`", stringify!($name), "`] as the `u32` message fields carry them.")]
        pub mod $module {
            $(pub const $konst: u32 = super::$name::$variant as u32;)+
        }
    };
}

wire_enum! {
    /// Who wrote a message (`Header::source`).
    pub enum Source in source {
        Unknown = 0, UNKNOWN, "unknown";
        Control = 1, CONTROL, "control";
        SimKinematic = 2, SIM_KINEMATIC, "sim_kinematic";
        SimMujoco = 3, SIM_MUJOCO, "sim_mujoco";
        G1Bridge = 4, G1_BRIDGE, "g1_bridge";
        Executive = 5, EXECUTIVE, "executive";
        Retarget = 6, RETARGET, "retarget";
        PathPlanner = 7, PATH_PLANNER, "path_planner";
        VlmGateway = 8, VLM_GATEWAY, "vlm_gateway";
        Supervisor = 9, SUPERVISOR, "supervisor";
        Replay = 10, REPLAY, "replay";
        Perception = 11, PERCEPTION, "perception";
        Camera = 12, CAMERA, "camera";
        Test = 100, TEST, "test";
    }
}

/// Common header of every message.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    /// Per-publisher sequence number, starting at 1 (0 = never written).
    pub seq: u64,
    /// CLOCK_MONOTONIC time of writing, ns.
    pub stamp_ns: u64,
    /// One of [`source`].
    pub source: u32,
    pub _reserved: u32,
}

/// Bit flags of [`RobotState::flags`].
pub mod state_flags {
    /// Root pose and base linear velocity are ground truth from a simulator (not an estimate).
    pub const GROUND_TRUTH: u32 = 1 << 0;
    /// The backend is in lockstep mode: it advances one tick per joint command.
    pub const LOCKSTEP: u32 = 1 << 1;
    /// The backend applied damping on its own because commands went stale.
    pub const BACKEND_DAMPING: u32 = 1 << 2;
    /// A torso IMU reading is present in `torso_imu_quat` / `torso_gyro`.
    pub const HAS_TORSO_IMU: u32 = 1 << 3;
    /// Root pose, base linear velocity and foot contacts come from the state estimator (kino_estimator), fed
    /// with this state's own IMU and encoder readings; absent when the estimate is stale or was refused.
    pub const ESTIMATED: u32 = 1 << 4;
}

/// Robot state: backend → control, executive, recorder.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::RobotState::v1")]
#[repr(C)]
pub struct RobotState {
    pub header: Header,
    /// Backend tick counter (physics step or bridge frame).
    pub tick: u64,
    /// Sequence number of the last joint command applied (lockstep handshake and latency tracing).
    pub applied_command_seq: u64,
    /// Base linear velocity, body frame, m/s.
    pub base_lin_vel: [f32; 3],
    /// Base angular velocity (pelvis gyro), body frame, rad/s.
    pub base_ang_vel: [f32; 3],
    /// Pelvis IMU orientation, w x y z.
    pub imu_quat: [f32; 4],
    /// Gravity direction in the body frame (unit vector).
    pub projected_gravity: [f32; 3],
    /// Pelvis accelerometer, body frame, m/s².
    pub accel: [f32; 3],
    pub q: [f32; NUM_JOINTS],
    pub dq: [f32; NUM_JOINTS],
    /// Estimated (or, in simulation, applied) joint torque, N·m.
    pub tau: [f32; NUM_JOINTS],
    /// Root (pelvis) position estimate in the world frame, m.
    pub root_pos: [f32; 3],
    /// Root orientation in the world frame, w x y z.
    pub root_quat: [f32; 4],
    /// Torso IMU (rt/secondary_imu on the G1), when `HAS_TORSO_IMU`.
    pub torso_imu_quat: [f32; 4],
    pub torso_gyro: [f32; 3],
    /// Foot contact estimates, left then right (0/1).
    pub foot_contact: [u8; 2],
    pub _pad: [u8; 2],
    /// [`state_flags`].
    pub flags: u32,
}

/// Object state: perception / mocap / sim → all.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::ObjectState::v2")]
#[repr(C)]
pub struct ObjectState {
    pub header: Header,
    pub pos: [f32; 3],
    pub quat: [f32; 4],
    pub half_extents: [f32; 3],
    pub object_id: u32,
    /// 1 when the pose is valid (object observed).
    pub valid: u8,
    /// 1 when the object is held by the robot: the MuJoCo backend judges it from contacts (the arms touch it and
    /// nothing but the robot does, over the last 50 ms); the kinematic plant by its attach rule; perception may not
    /// know.
    pub attached: u8,
    /// What touches the object, [`object_contact`] bits (0 where the source cannot tell).
    pub contacts: u8,
    /// Where the pose comes from, [`object_source`].
    pub source: u8,
    /// Age of the newest observation behind the pose, ms: 0 for a simulator's ground truth; from perception, the
    /// time since the last accepted detection (a pose held while the tags are occluded grows older until it is
    /// dropped: `valid` 0).
    pub age_ms: u32,
}

/// Values of [`ObjectState::source`].
pub mod object_source {
    /// A simulator's ground truth.
    pub const SIMULATOR: u8 = 0;
    /// The perception process (the head camera's AprilTags).
    pub const PERCEPTION: u8 = 1;
    /// A motion-capture system's bridge.
    pub const MOCAP: u8 = 2;
}

/// Bits of [`ObjectState::contacts`].
pub mod object_contact {
    /// The left arm (elbow outwards: forearm, wrist, hand).
    pub const LEFT_HAND: u8 = 1;
    /// The right arm (elbow outwards).
    pub const RIGHT_HAND: u8 = 2;
    /// Anything that is not the robot (the floor, another object).
    pub const ENVIRONMENT: u8 = 4;
    /// Both hands: grasped (held when nothing else touches it).
    pub const BOTH_HANDS: u8 = LEFT_HAND | RIGHT_HAND;
}

/// Control modes, shared by [`JointCommand::mode`] and [`ControlStatus::mode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ControlMode {
    /// Motors disabled (zero gains, zero torque).
    Passive = 0,
    /// kp = 0, kd from configuration: the safe fallback.
    Damping = 1,
    /// Interpolating from the measured pose to the default pose.
    StandUp = 2,
    /// Rate-limited interpolation to the goal's joint targets.
    HoldPose = 3,
    /// A learned policy drives the joints.
    Policy = 4,
}

impl TryFrom<u32> for ControlMode {
    type Error = u32;
    fn try_from(v: u32) -> Result<Self, u32> {
        ControlMode::from_u32(v).ok_or(v)
    }
}

impl ControlMode {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => Self::Passive,
            1 => Self::Damping,
            2 => Self::StandUp,
            3 => Self::HoldPose,
            4 => Self::Policy,
            _ => return None,
        })
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Passive => "passive",
            Self::Damping => "damping",
            Self::StandUp => "stand_up",
            Self::HoldPose => "hold_pose",
            Self::Policy => "policy",
        }
    }
}

/// Joint command: control → backend. The backend applies τ = kp (q − q_meas) + kd (dq − dq_meas) + τ_ff per joint.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::JointCommand::v1")]
#[repr(C)]
pub struct JointCommand {
    pub header: Header,
    /// Sequence number of the robot state this command was computed from.
    pub state_seq: u64,
    /// Goal id active when computed (0 = none).
    pub goal_id: u64,
    pub q: [f32; NUM_JOINTS],
    pub dq: [f32; NUM_JOINTS],
    pub kp: [f32; NUM_JOINTS],
    pub kd: [f32; NUM_JOINTS],
    pub tau_ff: [f32; NUM_JOINTS],
    /// [`ControlMode`] as u32.
    pub mode: u32,
    pub _pad: u32,
}

/// Goal kinds of [`Goal::kind`].
pub mod goal_kind {
    /// A whole-body keyframe (manipulation or posture).
    pub const KEYFRAME: u32 = 0;
    /// An intermediate locomotion goal from the path planner.
    pub const LOCOMOTION: u32 = 1;
}

/// Goal: executive → control. Keyframe K in the **world** frame; control converts it to the base frame every tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::Goal::v1")]
#[repr(C)]
pub struct Goal {
    pub header: Header,
    /// Unique, increasing id of this goal (0 = no goal).
    pub goal_id: u64,
    pub root_pos: [f32; 3],
    pub root_quat: [f32; 4],
    pub q: [f32; NUM_JOINTS],
    pub object_pos: [f32; 3],
    pub object_quat: [f32; 4],
    /// 1 when the keyframe involves a held object.
    pub has_object: u8,
    pub _pad: [u8; 3],
    /// Index of the keyframe in the library (u32::MAX when not from the library).
    pub library_index: u32,
    /// [`goal_kind`].
    pub kind: u32,
    /// Time the goal should take to reach, s.
    pub duration_s: f32,
}

/// Control status: control → executive, recorder. Published at a low rate (e.g. 50 Hz).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::ControlStatus::v1")]
#[repr(C)]
pub struct ControlStatus {
    pub header: Header,
    /// [`ControlMode`] as u32.
    pub mode: u32,
    /// Why the current mode was entered ([`mode_reason`]).
    pub mode_reason: u32,
    pub goal_id: u64,
    /// Goal-reaching errors: root position (m), joint RMSE (rad), object position (m).
    pub root_err_m: f32,
    pub joint_rmse_rad: f32,
    pub object_err_m: f32,
    /// 1 when the robot has been stationary over the control's window.
    pub stationary: u8,
    /// 1 when the loop runs with the real-time settings it asked for (affinity, FIFO, mlock all granted).
    pub rt_ok: u8,
    /// 1 when the active controller does not track the goal's joint targets (a velocity-commanded walking policy
    /// follows only the goal's root): `joint_rmse_rad` is then reported but is no goal-reaching criterion.
    pub joint_goal_untracked: u8,
    /// 1 while the active controller is still realising the goal (a whole-body controller that has not yet handed
    /// over, or whose stage trajectory has not ended): the robot may be still between two phases of one goal, so
    /// "stationary" alone is not "reached".
    pub goal_in_progress: u8,
    pub ticks: u64,
    pub overruns: u64,
    pub skipped_ticks: u64,
    /// Commands the safety layer refused or rewrote (non-finite, out of range).
    pub safety_interventions: u64,
    /// Heap allocations counted on the loop thread since start (must stay 0).
    pub loop_allocations: u64,
    /// Age of the robot state used in the last tick, µs.
    pub state_age_us: u32,
    pub wake_p50_us: f32,
    pub wake_p99_us: f32,
    pub wake_max_us: f32,
    pub compute_p50_us: f32,
    pub compute_p99_us: f32,
    pub compute_max_us: f32,
}

wire_enum! {
    /// Why control entered its current mode ([`ControlStatus::mode_reason`]).
    pub enum ModeReason in mode_reason {
        Startup = 0, STARTUP, "startup";
        StateStale = 1, STATE_STALE, "state_stale";
        NonFinite = 2, NON_FINITE, "non_finite";
        Operator = 3, OPERATOR, "operator";
        StandUpDone = 4, STAND_UP_DONE, "stand_up_done";
        GoalReceived = 5, GOAL_RECEIVED, "goal_received";
        PolicyFault = 6, POLICY_FAULT, "policy_fault";
        StateRecovered = 7, STATE_RECOVERED, "state_recovered";
        Fallen = 8, FALLEN, "fallen";
    }
}

impl ModeReason {
    /// A sentence fragment for the operator's log.
    pub fn describe(self) -> &'static str {
        match self {
            ModeReason::Startup => "startup",
            ModeReason::StateStale => "robot state stale",
            ModeReason::NonFinite => "non-finite command",
            ModeReason::Operator => "operator/supervisor override",
            ModeReason::StandUpDone => "stand-up finished",
            ModeReason::GoalReceived => "goal received",
            ModeReason::PolicyFault => "policy fault",
            ModeReason::StateRecovered => "robot state fresh again",
            ModeReason::Fallen => "robot fell (base tilt over the limit)",
        }
    }
}

/// Largest camera image carried on the bus (RGB8): 640 × 480.
pub const CAMERA_MAX_BYTES: usize = 640 * 480 * 3;

/// Which camera a [`CameraFrame`] is from.
pub mod camera_id {
    /// The third-person view of the scene (simulation only): what the VLM planner is shown.
    pub const THIRD_PERSON: u32 = 0;
    /// The G1's head camera (the RealSense D435 on the torso link, `d435_link` of the description).
    pub const HEAD: u32 = 1;

    /// Short name (channel and file names).
    pub fn name(id: u32) -> &'static str {
        match id {
            THIRD_PERSON => "third_person",
            HEAD => "head",
            _ => "unknown",
        }
    }
}

/// Camera frame: sim / camera → vlm_gateway, executive, recorder, live view. RGB8, row-major, `width * 3` bytes
/// per row. Every camera shares the topic; `camera` ([`camera_id`]) says which one a frame is from.
#[derive(Clone, Copy, ZeroCopySend)]
#[type_name("kino::CameraFrame::v2")]
#[repr(C)]
pub struct CameraFrame {
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// [`camera_id`].
    pub camera: u32,
    pub _reserved: u32,
    pub data: [u8; CAMERA_MAX_BYTES],
}

impl CameraFrame {
    /// The valid bytes of the image.
    pub fn pixels(&self) -> &[u8] {
        let n = (self.width as usize * self.height as usize * 3).min(CAMERA_MAX_BYTES);
        &self.data[..n]
    }
}

impl Default for CameraFrame {
    fn default() -> Self {
        Self {
            header: Header::default(),
            width: 0,
            height: 0,
            camera: camera_id::THIRD_PERSON,
            _reserved: 0,
            data: [0; CAMERA_MAX_BYTES],
        }
    }
}

impl core::fmt::Debug for CameraFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CameraFrame")
            .field("header", &self.header)
            .field("width", &self.width)
            .field("camera", &self.camera)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

/// Bounded UTF-8 text carried inside fixed-size messages.
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Text<const N: usize> {
    pub len: u32,
    pub bytes: [u8; N],
}

impl<const N: usize> Default for Text<N> {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0; N],
        }
    }
}

impl<const N: usize> Text<N> {
    pub const CAPACITY: usize = N;

    /// Copies `s` in, refusing text longer than the capacity (nothing is truncated silently).
    pub fn new(s: &str) -> Result<Self, TextTooLong> {
        let mut t = Self::default();
        t.set(s)?;
        Ok(t)
    }

    pub fn set(&mut self, s: &str) -> Result<(), TextTooLong> {
        if s.len() > N {
            return Err(TextTooLong {
                len: s.len(),
                capacity: N,
            });
        }
        self.bytes[..s.len()].copy_from_slice(s.as_bytes());
        self.len = s.len() as u32;
        Ok(())
    }

    /// The text, or `None` when the length or the bytes are invalid (a corrupted or hostile message).
    pub fn as_str(&self) -> Option<&str> {
        let n = self.len as usize;
        if n > N {
            return None;
        }
        core::str::from_utf8(&self.bytes[..n]).ok()
    }
}

impl<const N: usize> core::fmt::Debug for Text<N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.as_str() {
            Some(s) => write!(f, "{s:?}"),
            None => write!(f, "<invalid text, len {}>", self.len),
        }
    }
}

/// Text longer than a message's bounded field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextTooLong {
    pub len: usize,
    pub capacity: usize,
}

impl core::fmt::Display for TextTooLong {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "text of {} bytes exceeds the field's capacity of {} bytes",
            self.len, self.capacity
        )
    }
}

impl std::error::Error for TextTooLong {}

wire_enum! {
    /// Status codes of planner responses (`status` of the retarget, path and VLM replies; 0 = ok). Their names
    /// are spelt as the constants, as operators read them in error texts.
    pub enum Status in status {
        Ok = 0, OK, "OK";
        InvalidInput = 1, INVALID_INPUT, "INVALID_INPUT";
        NonFiniteInput = 2, NON_FINITE_INPUT, "NON_FINITE_INPUT";
        Unreachable = 3, UNREACHABLE, "UNREACHABLE";
        LimitsOutOfRange = 4, LIMITS_OUT_OF_RANGE, "LIMITS_OUT_OF_RANGE";
        TooManyGoals = 5, TOO_MANY_GOALS, "TOO_MANY_GOALS";
        Timeout = 6, TIMEOUT, "TIMEOUT";
        InvalidReply = 7, INVALID_REPLY, "INVALID_REPLY";
        Unavailable = 8, UNAVAILABLE, "UNAVAILABLE";
        Internal = 9, INTERNAL, "INTERNAL";
    }
}

/// A whole-body keyframe pose, used in planner requests and responses.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct KeyframePose {
    pub root_pos: [f32; 3],
    pub root_quat: [f32; 4],
    pub q: [f32; NUM_JOINTS],
    pub object_pos: [f32; 3],
    pub object_quat: [f32; 4],
    pub has_object: u8,
    pub _pad: [u8; 3],
}

/// An object frame: centre, rotation (w x y z) and half-extents.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ObjectFrame {
    pub pos: [f32; 3],
    pub quat: [f32; 4],
    pub half_extents: [f32; 3],
}

/// Retarget request: executive → retarget.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::RetargetRequest::v1")]
#[repr(C)]
pub struct RetargetRequest {
    pub header: Header,
    pub request_id: u64,
    /// The library keyframe (in the source object's world frame).
    pub keyframe: KeyframePose,
    /// The object frame the keyframe was recorded with (valid when `use_object`).
    pub source_object: ObjectFrame,
    /// The observed target object.
    pub target_object: ObjectFrame,
    /// The robot's current root pose (world).
    pub current_root_pos: [f32; 3],
    pub current_root_quat: [f32; 4],
    /// 1: retarget the whole body to the object; 0: only place the root.
    pub use_object: u8,
    pub _pad: [u8; 7],
}

/// Retarget response: retarget → executive.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::RetargetResponse::v1")]
#[repr(C)]
pub struct RetargetResponse {
    pub header: Header,
    pub request_id: u64,
    /// [`status`].
    pub status: u32,
    pub iterations: u32,
    /// Retargeted keyframe K* in the world frame.
    pub keyframe: KeyframePose,
    /// Final residuals per task: left sole, right sole, left palm, right palm, root (m).
    pub residuals_m: [f32; 5],
    pub _pad: u32,
    pub error: Text<256>,
}

/// Largest number of intermediate goals a path response carries.
pub const MAX_PATH_GOALS: usize = 32;

/// Path kinds of [`PathResponse::kind`].
pub mod path_kind {
    pub const NONE: u32 = 0;
    pub const ARC: u32 = 1;
    pub const DUBINS: u32 = 2;
}

/// Path request: executive → path_planner. Planar poses are (x, y, yaw).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::PathRequest::v1")]
#[repr(C)]
pub struct PathRequest {
    pub header: Header,
    pub request_id: u64,
    pub start: [f32; 3],
    pub goal: [f32; 3],
    /// Curvature limit, 1/m (0 = default 3.0).
    pub max_curvature: f32,
    /// Heading-change limit between goals, rad (0 = default 45°).
    pub max_heading_change: f32,
    /// Displacement limit between goals, m (0 = default 2.0).
    pub max_step: f32,
    /// Dense sampling step, m (0 = default).
    pub sample_step: f32,
}

/// Path response: path_planner → executive. Goals are world-frame planar poses, the last one the target.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::PathResponse::v1")]
#[repr(C)]
pub struct PathResponse {
    pub header: Header,
    pub request_id: u64,
    /// [`status`].
    pub status: u32,
    /// [`path_kind`].
    pub kind: u32,
    /// Dubins word as ASCII ("LSR"), zero-padded; empty for an arc.
    pub word: [u8; 4],
    pub num_segments: u32,
    pub segments_m: [f32; 3],
    pub length_m: f32,
    pub num_goals: u32,
    pub goals: [[f32; 3]; MAX_PATH_GOALS],
    pub error: Text<256>,
}

/// VLM request: executive → vlm_gateway.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::VlmRequest::v1")]
#[repr(C)]
pub struct VlmRequest {
    pub header: Header,
    pub request_id: u64,
    /// Camera frame sequence number to attach (0 = no image).
    pub camera_seq: u64,
    pub instruction: Text<1024>,
    /// The planner context as JSON.
    pub context_json: Text<4096>,
}

/// VLM reply: vlm_gateway → executive; only validated choices carry `status::OK`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::VlmReply::v1")]
#[repr(C)]
pub struct VlmReply {
    pub header: Header,
    pub request_id: u64,
    pub status: u32,
    pub keyframe_index: u32,
    pub keyframe: Text<64>,
    pub object_to_manipulate: u8,
    pub task_complete: u8,
    pub _pad: [u8; 6],
    /// Wall time of the whole request, µs, and the model's own share as reported by the server.
    pub latency_us: u64,
    pub model_us: u64,
    pub error: Text<256>,
}

/// A low-rate planner record (JSON) for the recorder and operators: executive → recorder.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::PlannerLog::v1")]
#[repr(C)]
pub struct PlannerLog {
    pub header: Header,
    pub json: Text<4096>,
}

/// Supervisor → backends: a request that overrides commands (e.g. damping when `control` died).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("kino::SafetyOverride::v1")]
#[repr(C)]
pub struct SafetyOverride {
    pub header: Header,
    /// [`ControlMode`] the backend must apply on its own (Damping), or Passive to clear.
    pub mode: u32,
    pub reason: Text<124>,
}

/// The topics of the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    RobotState,
    ObjectState,
    JointCommand,
    Goal,
    ControlStatus,
    Camera,
    PlannerLog,
    SafetyOverride,
    VlmRequest,
    VlmReply,
    /// Request–response services.
    Retarget,
    Path,
    /// A simulator's ground truth of the robot (a [`RobotState`]) while the robot state carries only what the
    /// robot itself measures (`sim --sensing robot`): for evaluation, never read by the runtime.
    GroundTruth,
    /// A simulator's ground truth of the object (an [`ObjectState`]) while perception publishes the object state
    /// the runtime uses: for evaluation, never read by the runtime.
    ObjectTruth,
}

impl Topic {
    pub const ALL: [Topic; 14] = [
        Topic::RobotState,
        Topic::ObjectState,
        Topic::JointCommand,
        Topic::Goal,
        Topic::ControlStatus,
        Topic::Camera,
        Topic::PlannerLog,
        Topic::SafetyOverride,
        Topic::VlmRequest,
        Topic::VlmReply,
        Topic::Retarget,
        Topic::Path,
        Topic::GroundTruth,
        Topic::ObjectTruth,
    ];

    /// Short name used in service names and recordings.
    pub fn name(self) -> &'static str {
        match self {
            Topic::RobotState => "robot_state",
            Topic::ObjectState => "object_state",
            Topic::JointCommand => "joint_command",
            Topic::Goal => "goal",
            Topic::ControlStatus => "control_status",
            Topic::Camera => "camera",
            Topic::PlannerLog => "planner_log",
            Topic::SafetyOverride => "safety_override",
            Topic::VlmRequest => "vlm_request",
            Topic::VlmReply => "vlm_reply",
            Topic::Retarget => "retarget",
            Topic::Path => "path",
            Topic::GroundTruth => "ground_truth",
            Topic::ObjectTruth => "object_truth",
        }
    }

    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Whether the 500 Hz control loop touches this topic. Such services must never block the loop: the bus
    /// refuses any configuration of them without overwrite-oldest overflow.
    pub fn touched_by_control_loop(self) -> bool {
        matches!(
            self,
            Topic::RobotState
                | Topic::ObjectState
                | Topic::JointCommand
                | Topic::Goal
                | Topic::ControlStatus
                | Topic::SafetyOverride
        )
    }

    /// Request–response services (the rest are publish–subscribe).
    pub fn is_request_response(self) -> bool {
        matches!(self, Topic::Retarget | Topic::Path)
    }
}

/// The service name of `topic` under `root`: `kino/<root>/v<SCHEMA_VERSION>/<topic>`.
///
/// The root separates robots and test runs on one machine; the version separates incompatible builds.
pub fn service_name(root: &str, topic: Topic) -> String {
    format!("kino/{root}/v{SCHEMA_VERSION}/{}", topic.name())
}

/// Validates a bus root: non-empty, `[A-Za-z0-9_-]`, at most 64 bytes (it becomes part of file names).
pub fn validate_root(root: &str) -> Result<(), String> {
    if root.is_empty() || root.len() > 64 {
        return Err(format!("bus root {root:?} must be 1 to 64 characters"));
    }
    if let Some(c) = root
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(format!(
            "bus root {root:?} contains {c:?}; use letters, digits, '_' and '-'"
        ));
    }
    Ok(())
}

/// Identity quaternion, w x y z.
pub const QUAT_IDENTITY: [f32; 4] = [1.0, 0.0, 0.0, 0.0];

/// Monotonic clock in ns (CLOCK_MONOTONIC), the time base of every header.
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the valid timespec we pass; CLOCK_MONOTONIC is always available on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl Header {
    /// A header stamped now.
    pub fn now(seq: u64, source: u32) -> Self {
        Self {
            seq,
            stamp_ns: monotonic_ns(),
            source,
            _reserved: 0,
        }
    }
}

/// All messages carry a header; this lets generic code (recorder, bus statistics) read it.
pub trait Message: Copy + Default + ZeroCopySend + core::fmt::Debug + 'static {
    const TOPIC: Topic;
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! message {
    ($t:ty, $topic:expr) => {
        impl Message for $t {
            const TOPIC: Topic = $topic;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}

message!(RobotState, Topic::RobotState);
message!(ObjectState, Topic::ObjectState);
message!(JointCommand, Topic::JointCommand);
message!(Goal, Topic::Goal);
message!(ControlStatus, Topic::ControlStatus);
message!(CameraFrame, Topic::Camera);
message!(PlannerLog, Topic::PlannerLog);
message!(SafetyOverride, Topic::SafetyOverride);
message!(VlmRequest, Topic::VlmRequest);
message!(VlmReply, Topic::VlmReply);
message!(RetargetRequest, Topic::Retarget);
message!(PathRequest, Topic::Path);

impl RetargetResponse {
    pub fn header(&self) -> &Header {
        &self.header
    }
}

impl PathResponse {
    /// The Dubins word as a string ("" for an arc).
    pub fn word_str(&self) -> &str {
        let n = self.word.iter().position(|&b| b == 0).unwrap_or(4);
        core::str::from_utf8(&self.word[..n]).unwrap_or("")
    }
}

impl JointCommand {
    /// A damping command: kp 0, kd given, zero torque, targets at the measured pose.
    pub fn damping(kd: &[f32; NUM_JOINTS], q_meas: &[f32; NUM_JOINTS]) -> Self {
        JointCommand {
            q: *q_meas,
            kd: *kd,
            mode: ControlMode::Damping as u32,
            ..Default::default()
        }
    }

    /// True when every numeric field is finite.
    pub fn is_finite(&self) -> bool {
        [&self.q, &self.dq, &self.kp, &self.kd, &self.tau_ff]
            .iter()
            .all(|a| a.iter().all(|v| v.is_finite()))
    }
}

impl RobotState {
    /// True when every numeric field is finite (a NaN anywhere makes the state unusable).
    pub fn is_finite(&self) -> bool {
        let arrays: [&[f32]; 12] = [
            &self.base_lin_vel,
            &self.base_ang_vel,
            &self.imu_quat,
            &self.projected_gravity,
            &self.accel,
            &self.q,
            &self.dq,
            &self.tau,
            &self.root_pos,
            &self.root_quat,
            &self.torso_imu_quat,
            &self.torso_gyro,
        ];
        arrays.iter().all(|a| a.iter().all(|v| v.is_finite()))
    }
}

impl Goal {
    /// True when every numeric field is finite.
    pub fn is_finite(&self) -> bool {
        let arrays: [&[f32]; 5] = [
            &self.root_pos,
            &self.root_quat,
            &self.q,
            &self.object_pos,
            &self.object_quat,
        ];
        arrays.iter().all(|a| a.iter().all(|v| v.is_finite())) && self.duration_s.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<E: Copy + PartialEq + core::fmt::Debug + TryFrom<u32, Error = u32> + Into<u32>>(
        all: &[E],
        name: fn(E) -> &'static str,
    ) {
        let mut names: Vec<&str> = all.iter().map(|&e| name(e)).collect();
        for &e in all {
            let code: u32 = e.into();
            assert_eq!(E::try_from(code), Ok(e));
        }
        assert_eq!(E::try_from(12345), Err(12345));
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len(), "names are unique");
    }

    #[test]
    fn every_wire_code_converts_to_its_enum_and_back_and_unknown_codes_are_refused() {
        check(Source::ALL, Source::name);
        check(ModeReason::ALL, ModeReason::name);
        check(Status::ALL, Status::name);
        assert_eq!(source::SIM_MUJOCO, 3);
        assert_eq!(mode_reason::STATE_RECOVERED, 7);
        assert_eq!(status::INTERNAL, 9);
        assert_eq!(ControlMode::try_from(4), Ok(ControlMode::Policy));
        assert_eq!(ControlMode::try_from(5), Err(5));
    }
}
