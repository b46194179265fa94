//! Keyframe retargeting: a library keyframe plus the observed object → the keyframe K* in the world frame.
//!
//! With the object flag set, the soles, the palms and the root of the keyframe are moved by the box-normalised
//! transform (the root horizontally only, the soles kept at their ground height), the body is turned by the
//! object's change of heading, and IK recovers the whole configuration. With the flag clear only the root is
//! placed: through the transform when both object frames are known, else at the robot's current position and
//! heading; the joints stay as they are and the object is zeroed (the paper's "object input set to zero").

use crate::ik::{IkError, IkOptions, IkReport, IkSolver, Method, Task, TaskResidual};
use crate::transform::{BoxError, BoxFrame, BoxTransform};
use glam::{DMat3, DQuat, DVec3};
use kino_robot::{quat_wxyz, G1Frames, Model, NUM_JOINTS};

/// A whole-body keyframe: root pose, joint angles (SDK order), object pose, object flag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframe {
    pub root_pos: DVec3,
    pub root_quat: DQuat,
    pub q: [f64; NUM_JOINTS],
    pub object_pos: DVec3,
    pub object_quat: DQuat,
    pub has_object: bool,
}

impl Keyframe {
    /// MuJoCo-layout `qpos` of this keyframe.
    pub fn qpos(&self) -> Vec<f64> {
        let mut q = Vec::with_capacity(7 + NUM_JOINTS);
        q.extend_from_slice(&self.root_pos.to_array());
        q.extend_from_slice(&[
            self.root_quat.w,
            self.root_quat.x,
            self.root_quat.y,
            self.root_quat.z,
        ]);
        q.extend_from_slice(&self.q);
        q
    }

    fn check_finite(&self) -> Result<(), RetargetError> {
        let fields: [(&'static str, bool); 5] = [
            ("keyframe root position", self.root_pos.is_finite()),
            ("keyframe root quaternion", self.root_quat.is_finite()),
            (
                "keyframe joint angles",
                self.q.iter().all(|v| v.is_finite()),
            ),
            ("keyframe object position", self.object_pos.is_finite()),
            ("keyframe object quaternion", self.object_quat.is_finite()),
        ];
        match fields.iter().find(|f| !f.1) {
            Some((name, _)) => Err(RetargetError::NonFinite(name)),
            None => Ok(()),
        }
    }
}

/// What to retarget, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetargetInput {
    /// The library keyframe, in the frame its source object is given in.
    pub keyframe: Keyframe,
    /// The object the keyframe was recorded with.
    pub source_object: Option<BoxFrame>,
    /// The observed object.
    pub target_object: Option<BoxFrame>,
    pub current_root_pos: DVec3,
    pub current_root_quat: DQuat,
    /// Retarget the whole body to the object (true) or only place the root (false).
    pub use_object: bool,
}

/// The retargeted keyframe and, when IK ran, its report.
#[derive(Debug, Clone, PartialEq)]
pub struct RetargetOutput {
    pub keyframe: Keyframe,
    pub ik: Option<IkReport>,
}

/// Why a keyframe could not be retargeted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RetargetError {
    #[error("invalid object: {0}")]
    InvalidObject(#[from] BoxError),
    #[error("the object flag is set but the {0} object is missing")]
    MissingObject(&'static str),
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
    #[error("targets unreachable within tolerance after {iterations} iterations: {}", crate::ik::fmt_residuals(.residuals))]
    Unreachable {
        iterations: usize,
        residuals: Vec<TaskResidual>,
    },
    #[error("IK failed: {0}")]
    Ik(IkError),
}

/// Settings of the retargeter.
#[derive(Debug, Clone, PartialEq)]
pub struct RetargetOptions {
    pub ik: IkOptions,
    /// Weight of the vertical sole residual relative to the horizontal one.
    pub foot_height_weight: f64,
    /// Weight of the sole orientation (keeps them flat, turned with the object).
    pub foot_orientation_weight: f64,
    /// Weight of the pelvis orientation.
    pub pelvis_orientation_weight: f64,
    /// Tolerance of hands and feet, m.
    pub effector_tol: f64,
    /// Tolerance of the root position, m.
    pub root_tol: f64,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions {
            // QP by default: same speed as DLS while no limit is active, and it slides along limits instead of
            // clamping (see the crate docs for the measurement).
            ik: IkOptions {
                method: Method::Qp,
                max_iter: 200,
                ..IkOptions::default()
            },
            foot_height_weight: 10.0,
            foot_orientation_weight: 0.3,
            pelvis_orientation_weight: 0.05,
            effector_tol: 1e-3,
            root_tol: 1e-2,
        }
    }
}

/// Names of the IK tasks, in the order of the bus response's residuals.
pub const TASK_NAMES: [&str; 5] = ["left_sole", "right_sole", "left_palm", "right_palm", "root"];

/// The retargeter for the G1 (owns the IK buffers).
#[derive(Debug, Clone)]
pub struct Retargeter {
    solver: IkSolver,
    frames: G1Frames,
    pub options: RetargetOptions,
}

impl Default for Retargeter {
    fn default() -> Self {
        Retargeter::new(Model::g1(), RetargetOptions::default())
    }
}

impl Retargeter {
    /// Panics if the model lacks the G1 IK frames (the shipped model has them).
    pub fn new(model: Model, options: RetargetOptions) -> Retargeter {
        let frames = G1Frames::new(&model).expect("model has the G1 IK frames");
        Retargeter {
            solver: IkSolver::new(model),
            frames,
            options,
        }
    }

    pub fn model(&self) -> &Model {
        self.solver.model()
    }

    pub fn frames(&self) -> G1Frames {
        self.frames
    }

    /// World positions of the soles, palms and root (in [`TASK_NAMES`] order) of a keyframe.
    pub fn effectors(&self, k: &Keyframe) -> [DVec3; 5] {
        let model = self.solver.model();
        let mut kin = model.kinematics();
        model.forward(&k.qpos(), &mut kin);
        let f = self.frames;
        [
            f.left_foot,
            f.right_foot,
            f.left_palm,
            f.right_palm,
            f.pelvis,
        ]
        .map(|fr| model.frame_pose(&kin, fr).0)
    }

    pub fn retarget(&mut self, input: &RetargetInput) -> Result<RetargetOutput, RetargetError> {
        input.keyframe.check_finite()?;
        if !input.current_root_pos.is_finite() {
            return Err(RetargetError::NonFinite("current root position"));
        }
        if !input.current_root_quat.is_finite() {
            return Err(RetargetError::NonFinite("current root quaternion"));
        }
        let kf = input.keyframe;
        let root_quat = kf.root_quat.normalize();
        if !input.use_object {
            let mut out = kf;
            out.root_quat = root_quat;
            match (input.source_object, input.target_object) {
                (Some(s), Some(t)) => {
                    let tr = BoxTransform::new(s, t);
                    out.root_pos = tr.root(kf.root_pos);
                    out.root_quat = (tr.yaw() * root_quat).normalize();
                }
                _ => {
                    // Keep the keyframe's height and tilt; take the robot's position and heading.
                    let turn =
                        yaw_of(input.current_root_quat.normalize()) * yaw_of(root_quat).inverse();
                    out.root_pos = DVec3::new(
                        input.current_root_pos.x,
                        input.current_root_pos.y,
                        kf.root_pos.z,
                    );
                    out.root_quat = (turn * root_quat).normalize();
                }
            }
            out.object_pos = DVec3::ZERO;
            out.object_quat = DQuat::IDENTITY;
            out.has_object = false;
            return Ok(RetargetOutput {
                keyframe: out,
                ik: None,
            });
        }
        let source = input
            .source_object
            .ok_or(RetargetError::MissingObject("source"))?;
        let target = input
            .target_object
            .ok_or(RetargetError::MissingObject("target"))?;
        let tr = BoxTransform::new(source, target);
        let yaw = tr.yaw();

        let model = self.solver.model();
        let mut kin = model.kinematics();
        let mut qpos = kf.qpos();
        model.forward(&qpos, &mut kin);
        let f = self.frames;
        let pose = |fr| model.frame_pose(&kin, fr);
        let (lf, lf_r) = pose(f.left_foot);
        let (rf, rf_r) = pose(f.right_foot);
        let (lp, _) = pose(f.left_palm);
        let (rp, _) = pose(f.right_palm);
        let (pelvis, pelvis_r) = pose(f.pelvis);
        let yaw_m = DMat3::from_quat(yaw);
        let o = &self.options;
        let sole = |p: DVec3| {
            let t = tr.point(p);
            DVec3::new(t.x, t.y, p.z)
        };
        let foot_w = DVec3::new(1.0, 1.0, o.foot_height_weight);
        let tol = Some(o.effector_tol);
        let tasks = [
            Task::position(TASK_NAMES[0], f.left_foot, sole(lf), foot_w, tol),
            Task::position(TASK_NAMES[1], f.right_foot, sole(rf), foot_w, tol),
            Task::position(TASK_NAMES[2], f.left_palm, tr.point(lp), DVec3::ONE, tol),
            Task::position(TASK_NAMES[3], f.right_palm, tr.point(rp), DVec3::ONE, tol),
            Task::position(
                TASK_NAMES[4],
                f.pelvis,
                tr.root(pelvis),
                DVec3::ONE,
                Some(o.root_tol),
            ),
            Task::orientation(
                "left_sole_orientation",
                f.left_foot,
                yaw_m * lf_r,
                o.foot_orientation_weight,
                None,
            ),
            Task::orientation(
                "right_sole_orientation",
                f.right_foot,
                yaw_m * rf_r,
                o.foot_orientation_weight,
                None,
            ),
            Task::orientation(
                "pelvis_orientation",
                f.pelvis,
                yaw_m * pelvis_r,
                o.pelvis_orientation_weight,
                None,
            ),
        ];
        // Initial guess: the keyframe moved rigidly with its root.
        let root0 = tr.root(kf.root_pos);
        let q0 = (yaw * root_quat).normalize();
        qpos[0..3].copy_from_slice(&root0.to_array());
        qpos[3..7].copy_from_slice(&[q0.w, q0.x, q0.y, q0.z]);
        let opts = self.options.ik.clone();
        let report = self
            .solver
            .solve(&mut qpos, &tasks, Some(&kf.q), &opts)
            .map_err(|e| match e {
                IkError::Unreachable {
                    iterations,
                    residuals,
                } => RetargetError::Unreachable {
                    iterations,
                    residuals,
                },
                other => RetargetError::Ik(other),
            })?;
        let mut out = kf;
        out.root_pos = DVec3::new(qpos[0], qpos[1], qpos[2]);
        out.root_quat = quat_wxyz([qpos[3], qpos[4], qpos[5], qpos[6]]).normalize();
        out.q.copy_from_slice(&qpos[7..]);
        out.object_pos = target.center;
        out.object_quat = target.rot;
        out.has_object = true;
        Ok(RetargetOutput {
            keyframe: out,
            ik: Some(report),
        })
    }

    /// The bus service: a [`ipc_schemas::RetargetRequest`] in, a response (status, K*, residuals) out.
    pub fn handle(&mut self, req: &ipc_schemas::RetargetRequest) -> ipc_schemas::RetargetResponse {
        use ipc_schemas::{status, RetargetResponse, Text};
        let mut resp = RetargetResponse {
            request_id: req.request_id,
            ..Default::default()
        };
        resp.header.source = ipc_schemas::source::RETARGET;
        let fail = |resp: &mut RetargetResponse, code: u32, msg: String| {
            resp.status = code;
            // Messages are bounded; cut at a character boundary rather than lose the whole text.
            let mut m = msg;
            while m.len() > Text::<256>::CAPACITY {
                m.pop();
            }
            resp.error = Text::new(&m).unwrap_or_default();
        };
        let input = match request_input(req) {
            Ok(i) => i,
            Err(e) => {
                let code = match e {
                    RetargetError::NonFinite(_) => status::NON_FINITE_INPUT,
                    _ => status::INVALID_INPUT,
                };
                fail(&mut resp, code, e.to_string());
                return resp;
            }
        };
        match self.retarget(&input) {
            Ok(out) => {
                resp.status = status::OK;
                resp.keyframe = keyframe_pose(&out.keyframe);
                if let Some(r) = &out.ik {
                    resp.iterations = r.iterations as u32;
                    for (k, t) in r.residuals.iter().take(5).enumerate() {
                        resp.residuals_m[k] = t.error as f32;
                    }
                }
            }
            Err(e) => {
                let code = match &e {
                    RetargetError::NonFinite(_) => status::NON_FINITE_INPUT,
                    RetargetError::InvalidObject(_) | RetargetError::MissingObject(_) => {
                        status::INVALID_INPUT
                    }
                    RetargetError::Unreachable {
                        iterations,
                        residuals,
                    } => {
                        resp.iterations = *iterations as u32;
                        for (k, t) in residuals.iter().take(5).enumerate() {
                            resp.residuals_m[k] = t.error as f32;
                        }
                        status::UNREACHABLE
                    }
                    RetargetError::Ik(_) => status::INTERNAL,
                };
                fail(&mut resp, code, e.to_string());
            }
        }
        resp
    }
}

/// Heading-only part of an orientation (rotation about world z).
pub fn yaw_of(q: DQuat) -> DQuat {
    let x = q * DVec3::X;
    if x.x.hypot(x.y) > 1e-6 {
        DQuat::from_rotation_z(x.y.atan2(x.x))
    } else {
        let y = q * DVec3::Y;
        DQuat::from_rotation_z((-y.x).atan2(y.y))
    }
}

fn v3(a: [f32; 3]) -> DVec3 {
    DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)
}

fn q4(a: [f32; 4]) -> DQuat {
    DQuat::from_xyzw(a[1] as f64, a[2] as f64, a[3] as f64, a[0] as f64)
}

fn object_frame(which: &'static str, o: &ipc_schemas::ObjectFrame) -> Result<BoxFrame, BoxError> {
    let f = |a: &[f32]| -> Vec<f64> { a.iter().map(|&v| v as f64).collect() };
    let (p, q, h) = (f(&o.pos), f(&o.quat), f(&o.half_extents));
    BoxFrame::new(
        which,
        [p[0], p[1], p[2]],
        [q[0], q[1], q[2], q[3]],
        [h[0], h[1], h[2]],
    )
}

/// Converts and checks a bus request.
pub fn request_input(req: &ipc_schemas::RetargetRequest) -> Result<RetargetInput, RetargetError> {
    let k = &req.keyframe;
    let mut q = [0.0; NUM_JOINTS];
    for (d, s) in q.iter_mut().zip(k.q.iter()) {
        *d = *s as f64;
    }
    let keyframe = Keyframe {
        root_pos: v3(k.root_pos),
        root_quat: q4(k.root_quat),
        q,
        object_pos: v3(k.object_pos),
        object_quat: q4(k.object_quat),
        has_object: k.has_object != 0,
    };
    keyframe.check_finite()?;
    let use_object = req.use_object != 0;
    let nonfinite = |o: &ipc_schemas::ObjectFrame| {
        o.pos
            .iter()
            .chain(o.quat.iter())
            .chain(o.half_extents.iter())
            .any(|v| !v.is_finite())
    };
    if nonfinite(&req.source_object) {
        return Err(RetargetError::NonFinite("source object"));
    }
    if nonfinite(&req.target_object) {
        return Err(RetargetError::NonFinite("target object"));
    }
    // An all-zero object frame means "none" (the bus has no optional fields).
    let given = |o: &ipc_schemas::ObjectFrame| o.half_extents != [0.0; 3] || o.quat != [0.0; 4];
    let source = given(&req.source_object)
        .then(|| object_frame("source", &req.source_object))
        .transpose()?;
    let target = given(&req.target_object)
        .then(|| object_frame("target", &req.target_object))
        .transpose()?;
    if use_object && source.is_none() {
        return Err(RetargetError::MissingObject("source"));
    }
    if use_object && target.is_none() {
        return Err(RetargetError::MissingObject("target"));
    }
    let current_root_quat = if req.current_root_quat == [0.0; 4] {
        DQuat::IDENTITY
    } else {
        q4(req.current_root_quat)
    };
    Ok(RetargetInput {
        keyframe,
        source_object: source,
        target_object: target,
        current_root_pos: v3(req.current_root_pos),
        current_root_quat,
        use_object,
    })
}

/// K* as the bus's keyframe pose.
pub fn keyframe_pose(k: &Keyframe) -> ipc_schemas::KeyframePose {
    let mut p = ipc_schemas::KeyframePose {
        root_pos: k.root_pos.as_vec3().to_array(),
        root_quat: [
            k.root_quat.w as f32,
            k.root_quat.x as f32,
            k.root_quat.y as f32,
            k.root_quat.z as f32,
        ],
        object_pos: k.object_pos.as_vec3().to_array(),
        object_quat: [
            k.object_quat.w as f32,
            k.object_quat.x as f32,
            k.object_quat.y as f32,
            k.object_quat.z as f32,
        ],
        has_object: k.has_object as u8,
        ..Default::default()
    };
    for (d, s) in p.q.iter_mut().zip(k.q.iter()) {
        *d = *s as f32;
    }
    p
}
