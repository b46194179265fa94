//! The compact robot description: a kinematic tree of rigid bodies with revolute joints under a floating base,
//! plus named sites (frames fixed to a body), written as TOML.
//!
//! The project ships its own G1 description in `data/g1_29dof.toml`, written by `urdf_to_description` from the
//! Unitree URDF (fixed links become sites of their moving parent, their inertials fused into it) plus the IK
//! sites of mjlab's G1 (soles and palms), which the URDF lacks. A test regenerates the file from the URDF and
//! requires it byte for byte.

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Errors while reading or writing a description.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    #[error("URDF {path}: {source}")]
    Urdf {
        path: String,
        source: urdf_rs::UrdfError,
    },
    #[error("description TOML: {0}")]
    Toml(#[from] toml::de::Error),
    #[error("writing description TOML: {0}")]
    TomlWrite(#[from] toml::ser::Error),
    #[error(
        "joint {joint}: type {kind} is not supported (revolute, continuous, fixed, floating only)"
    )]
    UnsupportedJoint { joint: String, kind: String },
    #[error("the tree has {0} roots; exactly one link must have no parent")]
    Roots(usize),
    #[error("body {body}: parent {parent} is unknown or comes after it")]
    BadParent { body: String, parent: String },
    #[error("site {site}: body {body} is unknown")]
    UnknownSiteBody { site: String, body: String },
    #[error("joint {joint}: axis {axis:?} has no direction")]
    ZeroAxis { joint: String, axis: [f64; 3] },
    #[error("joint {joint}: lower limit {lower} above upper limit {upper}")]
    BadLimits {
        joint: String,
        lower: f64,
        upper: f64,
    },
}

/// One revolute joint connecting a body to its parent; the rotation about `axis` (in the body frame) happens at
/// the body origin, after the fixed offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointDesc {
    pub name: String,
    /// Unit axis in the child body frame.
    pub axis: [f64; 3],
    /// Position limits, rad (±inf for a continuous joint).
    pub lower: f64,
    pub upper: f64,
    /// Effort limit, N·m.
    pub effort: f64,
    /// Velocity limit, rad/s.
    pub velocity: f64,
}

/// One rigid body. Bodies are listed parents first; the first one is the floating-base root.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyDesc {
    pub name: String,
    /// Parent body name; empty for the root.
    pub parent: String,
    /// Offset of the body frame in the parent frame (at zero joint angle).
    pub pos: [f64; 3],
    /// Rotation of the body frame in the parent frame, quaternion w, x, y, z.
    pub quat: [f64; 4],
    /// Mass, kg, including fused fixed links.
    pub mass: f64,
    /// Centre of mass in the body frame.
    pub com: [f64; 3],
    /// Inertia about the centre of mass in body axes: ixx, iyy, izz, ixy, ixz, iyz.
    pub inertia: [f64; 6],
    /// The joint to the parent; absent for the root (floating) and for bodies welded to their parent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointDesc>,
}

/// A named frame fixed to a body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteDesc {
    pub name: String,
    pub body: String,
    pub pos: [f64; 3],
    /// Quaternion w, x, y, z.
    pub quat: [f64; 4],
}

/// A whole robot description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Description {
    pub name: String,
    /// Where the facts come from.
    pub source: String,
    pub bodies: Vec<BodyDesc>,
    #[serde(default)]
    pub sites: Vec<SiteDesc>,
}

/// The shipped G1 29-DoF description (TOML text).
pub const G1_29DOF_TOML: &str = include_str!("../data/g1_29dof.toml");

/// IK sites the G1 URDF lacks, from mjlab's `g1.xml` (`left_foot`/`right_foot` soles at (0.04, 0, −0.037) in the
/// ankle-roll frames, `left_palm`/`right_palm` at (0.08, 0, 0) in the wrist-yaw frames).
pub fn g1_extra_sites() -> Vec<SiteDesc> {
    let s = |name: &str, body: &str, pos: [f64; 3]| SiteDesc {
        name: name.into(),
        body: body.into(),
        pos,
        quat: [1.0, 0.0, 0.0, 0.0],
    };
    vec![
        s("left_foot", "left_ankle_roll_link", [0.04, 0.0, -0.037]),
        s("right_foot", "right_ankle_roll_link", [0.04, 0.0, -0.037]),
        s("left_palm", "left_wrist_yaw_link", [0.08, 0.0, 0.0]),
        s("right_palm", "right_wrist_yaw_link", [0.08, 0.0, 0.0]),
    ]
}

impl Description {
    /// The shipped G1 description.
    pub fn g1() -> Description {
        Description::from_toml(G1_29DOF_TOML)
            .expect("the shipped G1 description parses (checked by tests)")
    }

    pub fn from_toml(text: &str) -> Result<Description, DescriptionError> {
        let d: Description = toml::from_str(text)?;
        d.validate()?;
        Ok(d)
    }

    pub fn to_toml(&self) -> Result<String, DescriptionError> {
        Ok(toml::to_string(self)?)
    }

    /// Structural checks: one root first, parents before children, known site bodies, sane joints.
    pub fn validate(&self) -> Result<(), DescriptionError> {
        let roots = self.bodies.iter().filter(|b| b.parent.is_empty()).count();
        if roots != 1 || self.bodies.first().is_none_or(|b| !b.parent.is_empty()) {
            return Err(DescriptionError::Roots(roots));
        }
        let mut seen: HashMap<&str, ()> = HashMap::new();
        for b in &self.bodies {
            if !b.parent.is_empty() && !seen.contains_key(b.parent.as_str()) {
                return Err(DescriptionError::BadParent {
                    body: b.name.clone(),
                    parent: b.parent.clone(),
                });
            }
            seen.insert(&b.name, ());
            if let Some(j) = &b.joint {
                if DVec3::from(j.axis).length() < 1e-9 {
                    return Err(DescriptionError::ZeroAxis {
                        joint: j.name.clone(),
                        axis: j.axis,
                    });
                }
                if j.lower.is_nan() || j.upper.is_nan() || j.lower > j.upper {
                    return Err(DescriptionError::BadLimits {
                        joint: j.name.clone(),
                        lower: j.lower,
                        upper: j.upper,
                    });
                }
            }
        }
        for s in &self.sites {
            if !seen.contains_key(s.body.as_str()) {
                return Err(DescriptionError::UnknownSiteBody {
                    site: s.name.clone(),
                    body: s.body.clone(),
                });
            }
        }
        Ok(())
    }

    /// Reads a URDF file and writes it as a description (see [`Description::from_urdf_str`]).
    pub fn from_urdf_file(
        path: &Path,
        extra_sites: &[SiteDesc],
    ) -> Result<Description, DescriptionError> {
        let robot = urdf_rs::read_file(path).map_err(|source| DescriptionError::Urdf {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_urdf_robot(&robot, extra_sites)
    }

    /// Converts URDF text. Links behind fixed joints become sites of their nearest moving ancestor (named after
    /// the link) with their inertials fused into it; `extra_sites` are appended. Bodies are ordered depth-first
    /// in the URDF's joint order, which for the G1 is the Unitree SDK motor order.
    pub fn from_urdf_str(
        text: &str,
        extra_sites: &[SiteDesc],
    ) -> Result<Description, DescriptionError> {
        let robot = urdf_rs::read_from_string(text).map_err(|source| DescriptionError::Urdf {
            path: "<string>".into(),
            source,
        })?;
        Self::from_urdf_robot(&robot, extra_sites)
    }

    fn from_urdf_robot(
        robot: &urdf_rs::Robot,
        extra_sites: &[SiteDesc],
    ) -> Result<Description, DescriptionError> {
        use urdf_rs::JointType;
        // A floating joint from a "world" link only marks the root; drop it.
        let joints: Vec<&urdf_rs::Joint> = robot
            .joints
            .iter()
            .filter(|j| j.joint_type != JointType::Floating)
            .collect();
        for j in &joints {
            match j.joint_type {
                JointType::Revolute | JointType::Continuous | JointType::Fixed => {}
                ref other => {
                    return Err(DescriptionError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            }
        }
        let child_of: HashMap<&str, &urdf_rs::Joint> =
            joints.iter().map(|j| (j.child.link.as_str(), *j)).collect();
        let links: HashMap<&str, &urdf_rs::Link> =
            robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !child_of.contains_key(n) && *n != "world")
            .collect();
        if roots.len() != 1 {
            return Err(DescriptionError::Roots(roots.len()));
        }

        let mut bodies: Vec<BodyDesc> = Vec::new();
        let mut sites: Vec<SiteDesc> = Vec::new();
        // Fused inertials per body: (mass, com, inertia about the body origin in body axes).
        let mut fused: Vec<Vec<(f64, DVec3, DMat3)>> = Vec::new();
        // Depth-first walk; each entry: link name, index of the moving body it belongs to, pose in that body.
        let mut stack: Vec<(&str, usize, DVec3, DQuat)> = Vec::new();
        let root = roots[0];
        bodies.push(BodyDesc {
            name: root.into(),
            parent: String::new(),
            pos: [0.0; 3],
            quat: [1.0, 0.0, 0.0, 0.0],
            mass: 0.0,
            com: [0.0; 3],
            inertia: [0.0; 6],
            joint: None,
        });
        fused.push(Vec::new());
        stack.push((root, 0, DVec3::ZERO, DQuat::IDENTITY));
        while let Some((link, body, pos, rot)) = stack.pop() {
            if let Some(l) = links.get(link) {
                let i = &l.inertial;
                let (ip, ir) = pose_of(&i.origin);
                let r = DMat3::from_quat(rot * ir);
                let c = pos + rot * ip;
                let t = &i.inertia;
                let local = DMat3::from_cols_array(&[
                    t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
                ]);
                fused[body].push((i.mass.value, c, r * local * r.transpose()));
            }
            // Children in URDF joint order; pushed on the stack reversed so the first one is walked first.
            let mut pending = Vec::new();
            for j in joints.iter().filter(|j| j.parent.link == link) {
                let (jp, jr) = pose_of(&j.origin);
                let child = j.child.link.as_str();
                if j.joint_type == JointType::Fixed {
                    let (p, r) = (pos + rot * jp, rot * jr);
                    sites.push(SiteDesc {
                        name: child.into(),
                        body: bodies[body].name.clone(),
                        pos: p.into(),
                        quat: wxyz(r),
                    });
                    pending.push((child, body, p, r));
                } else {
                    let axis = DVec3::from(j.axis.xyz.0);
                    if axis.length() < 1e-12 {
                        return Err(DescriptionError::ZeroAxis {
                            joint: j.name.clone(),
                            axis: j.axis.xyz.0,
                        });
                    }
                    let (lower, upper) = if j.joint_type == JointType::Continuous {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        (j.limit.lower, j.limit.upper)
                    };
                    // The joint frame of a fixed-link parent is expressed in the moving ancestor.
                    let (p, r) = (pos + rot * jp, rot * jr);
                    bodies.push(BodyDesc {
                        name: child.into(),
                        parent: bodies[body].name.clone(),
                        pos: p.into(),
                        quat: wxyz(r),
                        mass: 0.0,
                        com: [0.0; 3],
                        inertia: [0.0; 6],
                        joint: Some(JointDesc {
                            name: j.name.clone(),
                            axis: axis.normalize().into(),
                            lower,
                            upper,
                            effort: j.limit.effort,
                            velocity: j.limit.velocity,
                        }),
                    });
                    fused.push(Vec::new());
                    pending.push((child, bodies.len() - 1, DVec3::ZERO, DQuat::IDENTITY));
                }
            }
            stack.extend(pending.into_iter().rev());
        }
        // The stack pushes all children of a link before walking any of them, so bodies were appended in
        // breadth-within-depth order; reorder them depth-first (parents first, children in joint order).
        let order = depth_first(&bodies);
        let mut out_bodies = Vec::with_capacity(bodies.len());
        for &k in &order {
            let mut b = bodies[k].clone();
            let parts = &fused[k];
            let m: f64 = parts.iter().map(|p| p.0).sum();
            let c = if m > 0.0 {
                parts.iter().map(|p| p.1 * p.0).sum::<DVec3>() / m
            } else {
                DVec3::ZERO
            };
            let mut inertia = DMat3::ZERO;
            for &(mi, ci, ii) in parts {
                let d = ci - c;
                inertia += ii + (DMat3::IDENTITY * d.length_squared() - outer(d, d)) * mi;
            }
            b.mass = m;
            b.com = c.into();
            b.inertia = [
                inertia.x_axis.x,
                inertia.y_axis.y,
                inertia.z_axis.z,
                inertia.y_axis.x,
                inertia.z_axis.x,
                inertia.z_axis.y,
            ];
            out_bodies.push(b);
        }
        // Sites follow the body order, then the extra ones.
        let mut out_sites = Vec::with_capacity(sites.len() + extra_sites.len());
        for &k in &order {
            out_sites.extend(sites.iter().filter(|s| s.body == bodies[k].name).cloned());
        }
        out_sites.extend(extra_sites.iter().cloned());
        let d = Description {
            name: robot.name.clone(),
            source: format!(
                "URDF robot '{}', written by urdf_to_description",
                robot.name
            ),
            bodies: out_bodies,
            sites: out_sites,
        };
        d.validate()?;
        Ok(d)
    }
}

/// Body indices in depth-first order (children in their listed order).
fn depth_first(bodies: &[BodyDesc]) -> Vec<usize> {
    let mut out = Vec::with_capacity(bodies.len());
    let mut stack = vec![0usize];
    while let Some(k) = stack.pop() {
        out.push(k);
        let children: Vec<usize> = (0..bodies.len())
            .filter(|&c| bodies[c].parent == bodies[k].name && c != k)
            .collect();
        stack.extend(children.into_iter().rev());
    }
    out
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// URDF origin → (translation, rotation); URDF rpy is fixed-axis roll about x, then pitch about y, then yaw about z.
pub fn pose_of(p: &urdf_rs::Pose) -> (DVec3, DQuat) {
    (DVec3::from(p.xyz.0), rpy_quat(p.rpy.0))
}

/// Quaternion of URDF roll-pitch-yaw: R = Rz(yaw) · Ry(pitch) · Rx(roll).
pub fn rpy_quat(rpy: [f64; 3]) -> DQuat {
    DQuat::from_rotation_z(rpy[2]) * DQuat::from_rotation_y(rpy[1]) * DQuat::from_rotation_x(rpy[0])
}

fn wxyz(q: DQuat) -> [f64; 4] {
    // One sign convention (w ≥ 0) so the written file is canonical.
    let q = if q.w < 0.0 { -q } else { q };
    [q.w, q.x, q.y, q.z]
}
