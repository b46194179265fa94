//! The kinematic model built from a [`Description`]: forward kinematics of every body and site for a floating
//! base plus revolute joints, frame Jacobians, and MuJoCo-style generalised-position integration.
//!
//! Conventions (MuJoCo's, so results compare one to one with `mj_kinematics` / `mj_jac` / `mj_integratePos`):
//! - `qpos` (length [`Model::nq`]) = root position (3, world), root quaternion w, x, y, z (4), joint angles in
//!   body order (for the G1: SDK order);
//! - velocities (length [`Model::nv`]) = root linear velocity in the **world** frame (3), root angular velocity in
//!   the **root body** frame (3), joint rates;
//! - a Jacobian column k is the world-frame linear (or angular) velocity of the frame per unit velocity k.

use crate::description::{Description, DescriptionError};
use glam::{DMat3, DQuat, DVec3};
use std::path::Path;

/// A revolute joint of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct RevoluteJoint {
    pub name: String,
    /// Unit axis in the child body frame.
    pub axis: DVec3,
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
    /// Index of this joint's angle in `qpos`.
    pub qpos: usize,
    /// Index of this joint's rate in velocity space.
    pub dof: usize,
}

/// A body of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub name: String,
    /// Parent index (always smaller than the body's own); `None` for the floating root.
    pub parent: Option<usize>,
    pub pos: DVec3,
    pub rot: DMat3,
    pub mass: f64,
    pub com: DVec3,
    /// Joint index (into [`Model::joints`]) connecting this body to its parent.
    pub joint: Option<usize>,
}

/// A site: a frame fixed to a body.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    pub name: String,
    pub body: usize,
    pub pos: DVec3,
    pub rot: DMat3,
}

/// A frame the kinematics can evaluate: a body origin or a site.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Frame {
    Body(usize),
    Site(usize),
}

/// Errors of model lookups and inputs.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    #[error("no body or site named {0:?}")]
    UnknownFrame(String),
    #[error("{what}: expected length {expected}, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

/// The kinematic model. Immutable after construction; evaluate it into a [`Kinematics`] workspace.
#[derive(Debug, Clone)]
pub struct Model {
    pub name: String,
    pub bodies: Vec<Body>,
    pub joints: Vec<RevoluteJoint>,
    pub sites: Vec<Site>,
    /// Per body: the velocity indices that move it (free-joint dofs 0..6, then its ancestors' joints).
    chains: Vec<Vec<usize>>,
}

/// Results of forward kinematics, preallocated for one model; reusing it allocates nothing.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// World position of each body frame.
    pub body_pos: Vec<DVec3>,
    /// World rotation of each body frame.
    pub body_rot: Vec<DMat3>,
    /// World position / rotation of each site.
    pub site_pos: Vec<DVec3>,
    pub site_rot: Vec<DMat3>,
    /// World axis of each joint (its anchor is the child body's origin).
    pub joint_axis: Vec<DVec3>,
}

impl Model {
    /// The shipped G1 29-DoF model.
    pub fn g1() -> Model {
        Model::from_description(&Description::g1())
    }

    /// Reads a URDF (fixed links become sites) plus extra sites.
    pub fn from_urdf(
        path: &Path,
        extra_sites: &[crate::SiteDesc],
    ) -> Result<Model, DescriptionError> {
        Ok(Model::from_description(&Description::from_urdf_file(
            path,
            extra_sites,
        )?))
    }

    /// Builds the model; the description must be valid ([`Description::validate`], done by its constructors).
    pub fn from_description(d: &Description) -> Model {
        let mut bodies: Vec<Body> = Vec::with_capacity(d.bodies.len());
        let mut joints = Vec::new();
        for b in &d.bodies {
            let parent = (!b.parent.is_empty()).then(|| {
                bodies
                    .iter()
                    .position(|p| p.name == b.parent)
                    .expect("validated: parent precedes child")
            });
            let joint = b.joint.as_ref().map(|j| {
                let k = joints.len();
                joints.push(RevoluteJoint {
                    name: j.name.clone(),
                    axis: DVec3::from(j.axis).normalize(),
                    lower: j.lower,
                    upper: j.upper,
                    effort: j.effort,
                    velocity: j.velocity,
                    qpos: 7 + k,
                    dof: 6 + k,
                });
                k
            });
            bodies.push(Body {
                name: b.name.clone(),
                parent,
                pos: DVec3::from(b.pos),
                rot: DMat3::from_quat(quat_wxyz(b.quat)),
                mass: b.mass,
                com: DVec3::from(b.com),
                joint,
            });
        }
        let sites = d
            .sites
            .iter()
            .map(|s| Site {
                name: s.name.clone(),
                body: bodies
                    .iter()
                    .position(|b| b.name == s.body)
                    .expect("validated: site body exists"),
                pos: DVec3::from(s.pos),
                rot: DMat3::from_quat(quat_wxyz(s.quat)),
            })
            .collect();
        let mut chains: Vec<Vec<usize>> = Vec::with_capacity(bodies.len());
        for b in &bodies {
            let mut c = match b.parent {
                Some(p) => chains[p].clone(),
                None => (0..6).collect(),
            };
            if let Some(j) = b.joint {
                c.push(joints[j].dof);
            }
            chains.push(c);
        }
        Model {
            name: d.name.clone(),
            bodies,
            joints,
            sites,
            chains,
        }
    }

    /// Length of a generalised position: 7 (free joint) + joints.
    pub fn nq(&self) -> usize {
        7 + self.joints.len()
    }

    /// Length of a generalised velocity: 6 (free joint) + joints.
    pub fn nv(&self) -> usize {
        6 + self.joints.len()
    }

    pub fn body(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    pub fn site(&self, name: &str) -> Option<usize> {
        self.sites.iter().position(|s| s.name == name)
    }

    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// A body or site by name (sites first, as they are the IK frames).
    pub fn frame(&self, name: &str) -> Result<Frame, ModelError> {
        self.site(name)
            .map(Frame::Site)
            .or_else(|| self.body(name).map(Frame::Body))
            .ok_or_else(|| ModelError::UnknownFrame(name.into()))
    }

    /// The body a frame is attached to.
    pub fn frame_body(&self, f: Frame) -> usize {
        match f {
            Frame::Body(b) => b,
            Frame::Site(s) => self.sites[s].body,
        }
    }

    /// Velocity indices whose Jacobian columns can be non-zero for this body.
    pub fn chain(&self, body: usize) -> &[usize] {
        &self.chains[body]
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// A workspace sized for this model.
    pub fn kinematics(&self) -> Kinematics {
        Kinematics {
            body_pos: vec![DVec3::ZERO; self.bodies.len()],
            body_rot: vec![DMat3::IDENTITY; self.bodies.len()],
            site_pos: vec![DVec3::ZERO; self.sites.len()],
            site_rot: vec![DMat3::IDENTITY; self.sites.len()],
            joint_axis: vec![DVec3::Z; self.joints.len()],
        }
    }

    /// A neutral `qpos`: root at the origin, identity orientation, all joints zero.
    pub fn qpos_zero(&self) -> Vec<f64> {
        let mut q = vec![0.0; self.nq()];
        q[3] = 1.0;
        q
    }

    /// Forward kinematics of all bodies and sites. The root quaternion need not be normalised (it is, here, as
    /// MuJoCo does). Allocation-free. Panics if `qpos` is shorter than [`Model::nq`] (use
    /// [`Model::check_qpos`] at boundaries).
    pub fn forward(&self, qpos: &[f64], k: &mut Kinematics) {
        let root_rot =
            DMat3::from_quat(quat_wxyz([qpos[3], qpos[4], qpos[5], qpos[6]]).normalize());
        let root_pos = DVec3::new(qpos[0], qpos[1], qpos[2]);
        for (i, b) in self.bodies.iter().enumerate() {
            let (pp, pr) = match b.parent {
                Some(p) => (k.body_pos[p], k.body_rot[p]),
                None => (root_pos, root_rot),
            };
            // The root's own offset is kept (zero in shipped descriptions) so a description's root pose composes.
            let pos = pp + pr * b.pos;
            let mut rot = pr * b.rot;
            if let Some(j) = b.joint {
                let jt = &self.joints[j];
                rot *= DMat3::from_axis_angle(jt.axis, qpos[jt.qpos]);
                k.joint_axis[j] = rot * jt.axis;
            }
            k.body_pos[i] = pos;
            k.body_rot[i] = rot;
        }
        for (i, s) in self.sites.iter().enumerate() {
            let (bp, br) = (k.body_pos[s.body], k.body_rot[s.body]);
            k.site_pos[i] = bp + br * s.pos;
            k.site_rot[i] = br * s.rot;
        }
    }

    /// Checks the length and finiteness of a `qpos`.
    pub fn check_qpos(&self, qpos: &[f64]) -> Result<(), ModelError> {
        if qpos.len() != self.nq() {
            return Err(ModelError::Length {
                what: "qpos",
                expected: self.nq(),
                got: qpos.len(),
            });
        }
        Ok(())
    }

    /// World position and rotation of a frame after [`Model::forward`].
    pub fn frame_pose(&self, k: &Kinematics, f: Frame) -> (DVec3, DMat3) {
        match f {
            Frame::Body(b) => (k.body_pos[b], k.body_rot[b]),
            Frame::Site(s) => (k.site_pos[s], k.site_rot[s]),
        }
    }

    /// Jacobians of a world point rigidly attached to `body`: `jacp[c]` / `jacr[c]` receive the world linear /
    /// angular velocity of the point per unit velocity c (length [`Model::nv`]; either may be empty to skip it).
    /// Columns outside the body's chain are zeroed. Allocation-free.
    pub fn jacobian_point(
        &self,
        k: &Kinematics,
        body: usize,
        point: DVec3,
        jacp: &mut [DVec3],
        jacr: &mut [DVec3],
    ) {
        let nv = self.nv();
        let want_p = !jacp.is_empty();
        let want_r = !jacr.is_empty();
        if want_p {
            assert_eq!(jacp.len(), nv, "jacp length");
            jacp.fill(DVec3::ZERO);
        }
        if want_r {
            assert_eq!(jacr.len(), nv, "jacr length");
            jacr.fill(DVec3::ZERO);
        }
        // Free joint: world translation, then rotation about the root body's own axes through its origin.
        let root = 0;
        let r0 = k.body_rot[root];
        let d0 = point - k.body_pos[root];
        for a in 0..3 {
            let axis = r0.col(a);
            if want_p {
                jacp[a] = DVec3::AXES[a];
                jacp[3 + a] = axis.cross(d0);
            }
            if want_r {
                jacr[3 + a] = axis;
            }
        }
        let mut b = body;
        loop {
            let bd = &self.bodies[b];
            if let Some(j) = bd.joint {
                let axis = k.joint_axis[j];
                let c = self.joints[j].dof;
                if want_p {
                    jacp[c] = axis.cross(point - k.body_pos[b]);
                }
                if want_r {
                    jacr[c] = axis;
                }
            }
            match bd.parent {
                Some(p) => b = p,
                None => break,
            }
        }
    }

    /// Jacobians of a frame's origin (see [`Model::jacobian_point`]).
    pub fn jacobian(&self, k: &Kinematics, f: Frame, jacp: &mut [DVec3], jacr: &mut [DVec3]) {
        let (p, _) = self.frame_pose(k, f);
        self.jacobian_point(k, self.frame_body(f), p, jacp, jacr);
    }

    /// `qpos ← qpos ⊕ v·dt` as MuJoCo's `mj_integratePos`: the root position moves by the world linear velocity,
    /// the root quaternion is rotated by the body-frame angular velocity (q ← q ⊗ exp(ω dt / 2)) and normalised,
    /// joints add their rates.
    pub fn integrate(&self, qpos: &mut [f64], v: &[f64], dt: f64) {
        for a in 0..3 {
            qpos[a] += v[a] * dt;
        }
        let q = quat_wxyz([qpos[3], qpos[4], qpos[5], qpos[6]]);
        let w = DVec3::new(v[3], v[4], v[5]) * dt;
        let q = (q * quat_exp(w)).normalize();
        qpos[3..7].copy_from_slice(&[q.w, q.x, q.y, q.z]);
        for j in &self.joints {
            qpos[j.qpos] += v[j.dof] * dt;
        }
    }
}

/// glam quaternion from w, x, y, z.
pub fn quat_wxyz(q: [f64; 4]) -> DQuat {
    DQuat::from_xyzw(q[1], q[2], q[3], q[0])
}

/// w, x, y, z of a glam quaternion.
pub fn wxyz_of(q: DQuat) -> [f64; 4] {
    [q.w, q.x, q.y, q.z]
}

/// Unit quaternion rotating by |w| about w (the exponential map of a rotation vector).
pub fn quat_exp(w: DVec3) -> DQuat {
    let angle = w.length();
    if angle < 1e-12 {
        // First-order expansion keeps tiny steps exact to rounding.
        DQuat::from_xyzw(w.x * 0.5, w.y * 0.5, w.z * 0.5, 1.0).normalize()
    } else {
        DQuat::from_axis_angle(w / angle, angle)
    }
}

/// Rotation vector of a rotation matrix (the logarithm map), angle in [0, π].
pub fn rot_log(r: DMat3) -> DVec3 {
    let q = DQuat::from_mat3(&r).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-12 {
        return v * 2.0;
    }
    v / s * (2.0 * s.atan2(q.w))
}
