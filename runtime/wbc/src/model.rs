//! The robot model at one configuration: frames, Jacobians, centre of mass, and the contact-consistent gravity
//! compensation. All workspaces are allocated in [`WholeBody::new`]; evaluation allocates nothing.

use glam::{DMat3, DVec3};
use kino_robot::{Frame, Kinematics, Model, NUM_JOINTS};
use nalgebra::{SMatrix, SVector};

use crate::WbcError;

/// Velocities of the floating-base G1: free joint (6) + 29 joints.
pub const NV: usize = 6 + NUM_JOINTS;
/// Position coordinates: root position (3) + quaternion (4) + 29 joints.
pub const NQ: usize = 7 + NUM_JOINTS;
const GRAVITY: f64 = 9.81;

/// A Jacobian: column `c` is the world velocity per unit of velocity `c`.
pub type Jac = [DVec3; NV];

/// Indices of the frames the controller uses.
#[derive(Debug, Clone, Copy)]
pub struct Frames {
    pub pelvis: usize,
    pub torso: usize,
    /// Foot bodies (ankle roll links), left then right.
    pub feet: [usize; 2],
    /// Knee bodies, left then right.
    pub knees: [usize; 2],
    /// Wrist centres (the wrist yaw link origins, on the wrist pitch and yaw axes: their position does not depend
    /// on the two weak wrist joints), left then right.
    pub wrists: [usize; 2],
    /// Palm sites, left then right.
    pub palms: [Frame; 2],
}

/// The model plus its evaluation workspace.
pub struct WholeBody {
    pub model: Model,
    pub kin: Kinematics,
    pub frames: Frames,
    pub mass: f64,
    /// Scratch Jacobians.
    jp: Jac,
    jcom: Jac,
    feet_p: [Jac; 2],
    feet_r: [Jac; 2],
}

fn body(model: &Model, name: &str) -> Result<usize, WbcError> {
    model
        .body(name)
        .ok_or_else(|| WbcError::Model(kino_robot::ModelError::UnknownFrame(name.to_string())))
}

impl WholeBody {
    /// The G1 29-DoF model (or any model with the G1's frame names and size).
    pub fn new(model: Model) -> Result<Self, WbcError> {
        if model.nv() != NV || model.nq() != NQ {
            return Err(WbcError::Size { got: model.nv() });
        }
        let frames = Frames {
            pelvis: body(&model, "pelvis")?,
            torso: body(&model, "torso_link")?,
            feet: [
                body(&model, "left_ankle_roll_link")?,
                body(&model, "right_ankle_roll_link")?,
            ],
            knees: [
                body(&model, "left_knee_link")?,
                body(&model, "right_knee_link")?,
            ],
            wrists: [
                body(&model, "left_wrist_yaw_link")?,
                body(&model, "right_wrist_yaw_link")?,
            ],
            palms: [model.frame("left_palm")?, model.frame("right_palm")?],
        };
        let kin = model.kinematics();
        let mass = model.total_mass();
        Ok(Self {
            model,
            kin,
            frames,
            mass,
            jp: [DVec3::ZERO; NV],
            jcom: [DVec3::ZERO; NV],
            feet_p: [[DVec3::ZERO; NV]; 2],
            feet_r: [[DVec3::ZERO; NV]; 2],
        })
    }

    /// Forward kinematics at `qpos` (length [`NQ`]).
    pub fn forward(&mut self, qpos: &[f64; NQ]) {
        self.model.forward(qpos, &mut self.kin);
    }

    pub fn body_pos(&self, b: usize) -> DVec3 {
        self.kin.body_pos[b]
    }

    pub fn body_rot(&self, b: usize) -> DMat3 {
        self.kin.body_rot[b]
    }

    pub fn palm_pos(&self, side: usize) -> DVec3 {
        self.model.frame_pose(&self.kin, self.frames.palms[side]).0
    }

    pub fn palm_rot(&self, side: usize) -> DMat3 {
        self.model.frame_pose(&self.kin, self.frames.palms[side]).1
    }

    /// Whole-robot centre of mass (after [`WholeBody::forward`]).
    pub fn com(&self) -> DVec3 {
        let mut c = DVec3::ZERO;
        for (i, b) in self.model.bodies.iter().enumerate() {
            c += b.mass * (self.kin.body_pos[i] + self.kin.body_rot[i] * b.com);
        }
        c / self.mass
    }

    /// Jacobian of the centre of mass into `out`.
    pub fn com_jacobian(&mut self, out: &mut Jac) {
        out.fill(DVec3::ZERO);
        for i in 0..self.model.bodies.len() {
            let b = &self.model.bodies[i];
            if b.mass <= 0.0 {
                continue;
            }
            let w = b.mass / self.mass;
            let p = self.kin.body_pos[i] + self.kin.body_rot[i] * b.com;
            self.model
                .jacobian_point(&self.kin, i, p, &mut self.jp, &mut []);
            for (o, j) in out.iter_mut().zip(self.jp.iter()) {
                *o += w * *j;
            }
        }
    }

    /// Position and rotation Jacobians of a point fixed to body `b`.
    pub fn point_jacobian(&self, b: usize, p: DVec3, jp: &mut Jac, jr: &mut Jac) {
        self.model.jacobian_point(&self.kin, b, p, jp, jr);
    }

    /// Joint torques that hold the current configuration statically with both feet on the ground: the generalised
    /// gravity force `g` (plus a held object's weight and moment at the palms, split between the hands), with the
    /// floating-base rows balanced by the minimum-norm pair of foot wrenches `f` (`g_base = J_c,baseᵀ f`), so
    /// `τ = g_joints − J_c,jointsᵀ f`. `object` = (mass, world centre of mass) of a held object.
    pub fn gravity_compensation(
        &mut self,
        object: Option<(f64, DVec3)>,
        tau: &mut [f64; NUM_JOINTS],
    ) {
        let mut g = [0.0f64; NV];
        let mut jcom = [DVec3::ZERO; NV];
        self.com_jacobian(&mut jcom);
        self.jcom = jcom;
        for (gk, j) in g.iter_mut().zip(self.jcom.iter()) {
            *gk = GRAVITY * self.mass * j.z;
        }
        if let Some((m, c)) = object {
            let f = DVec3::new(0.0, 0.0, 0.5 * m * GRAVITY);
            for side in 0..2 {
                let palm = self.frames.palms[side];
                let (p, _) = self.model.frame_pose(&self.kin, palm);
                let b = self.model.frame_body(palm);
                let mut jp = [DVec3::ZERO; NV];
                let mut jr = [DVec3::ZERO; NV];
                self.model.jacobian_point(&self.kin, b, p, &mut jp, &mut jr);
                let moment = (c - p).cross(f);
                for k in 0..NV {
                    g[k] += jp[k].dot(f) + jr[k].dot(moment);
                }
            }
        }
        for s in 0..2 {
            let b = self.frames.feet[s];
            let p = self.kin.body_pos[b];
            let (fp, fr) = (&mut self.feet_p[s], &mut self.feet_r[s]);
            self.model.jacobian_point(&self.kin, b, p, fp, fr);
        }
        // A = J_c,baseᵀ (6 × 12); f = Aᵀ (A Aᵀ)⁻¹ g_base.
        let mut a = SMatrix::<f64, 6, 12>::zeros();
        for s in 0..2 {
            for k in 0..6 {
                for r in 0..3 {
                    a[(k, 6 * s + r)] = self.feet_p[s][k][r];
                    a[(k, 6 * s + 3 + r)] = self.feet_r[s][k][r];
                }
            }
        }
        let gb = SVector::<f64, 6>::from_fn(|k, _| g[k]);
        let aat = a * a.transpose() + SMatrix::<f64, 6, 6>::identity() * 1e-9;
        let f = match aat.cholesky() {
            Some(ch) => a.transpose() * ch.solve(&gb),
            None => SVector::<f64, 12>::zeros(),
        };
        for (j, t) in tau.iter_mut().enumerate() {
            let k = 6 + j;
            let mut s = g[k];
            for side in 0..2 {
                for r in 0..3 {
                    s -= self.feet_p[side][k][r] * f[6 * side + r];
                    s -= self.feet_r[side][k][r] * f[6 * side + 3 + r];
                }
            }
            *t = s;
        }
    }

    /// Torques that make the palms push with `force` (world, one per hand) — the squeeze of a two-handed grasp.
    /// The two forces cancel on the object, so no base row needs balancing.
    pub fn palm_force_torques(&mut self, force: [DVec3; 2], tau: &mut [f64; NUM_JOINTS]) {
        for (side, f) in force.iter().enumerate() {
            let palm = self.frames.palms[side];
            let (p, _) = self.model.frame_pose(&self.kin, palm);
            let b = self.model.frame_body(palm);
            self.model
                .jacobian_point(&self.kin, b, p, &mut self.jp, &mut []);
            for (j, t) in tau.iter_mut().enumerate() {
                *t += self.jp[6 + j].dot(*f);
            }
        }
    }

    /// Integrates `qpos ← qpos ⊕ v` (MuJoCo's convention).
    pub fn integrate(&self, qpos: &mut [f64; NQ], v: &[f64; NV]) {
        self.model.integrate(qpos, v, 1.0);
    }

    /// Joint limits of joint `j` (SDK order).
    pub fn limits(&self, j: usize) -> (f64, f64) {
        let jt = &self.model.joints[j];
        (jt.lower, jt.upper)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing() -> (WholeBody, [f64; NQ]) {
        let wb = WholeBody::new(Model::g1()).unwrap();
        let mut q = [0.0; NQ];
        q[2] = 0.76;
        q[3] = 1.0;
        q[7..].copy_from_slice(&kino_robot::default_pose());
        (wb, q)
    }

    #[test]
    fn gravity_compensation_balances_the_base_and_loads_the_knees_of_a_standing_robot() {
        let (mut wb, q) = standing();
        wb.forward(&q);
        let mut tau = [0.0; NUM_JOINTS];
        wb.gravity_compensation(None, &mut tau);
        // Knees bent under the weight need torque of the same sign on both sides; the arms hold their own weight.
        assert!(tau[3].abs() > 5.0 && tau[9].abs() > 5.0, "{tau:?}");
        assert!((tau[3] - tau[9]).abs() < 0.5, "symmetric stance: {tau:?}");
        assert!(tau.iter().all(|t| t.is_finite()));
    }

    #[test]
    fn com_jacobian_matches_finite_differences() {
        let (mut wb, q) = standing();
        wb.forward(&q);
        let c0 = wb.com();
        let mut j = [DVec3::ZERO; NV];
        wb.com_jacobian(&mut j);
        for k in [0, 4, 6, 9, 14, 18] {
            let mut v = [0.0; NV];
            v[k] = 1e-6;
            let mut q1 = q;
            wb.integrate(&mut q1, &v);
            wb.forward(&q1);
            let d = (wb.com() - c0) / 1e-6;
            assert!((d - j[k]).length() < 1e-4, "column {k}: {d} vs {}", j[k]);
        }
    }

    #[test]
    fn a_held_object_adds_its_weight_to_the_arms() {
        let (mut wb, q) = standing();
        wb.forward(&q);
        let mut free = [0.0; NUM_JOINTS];
        wb.gravity_compensation(None, &mut free);
        let mut loaded = [0.0; NUM_JOINTS];
        let c = 0.5 * (wb.palm_pos(0) + wb.palm_pos(1)) + DVec3::new(0.1, 0.0, 0.0);
        wb.gravity_compensation(Some((2.0, c)), &mut loaded);
        // Shoulder pitch carries the object's weight in front of the body.
        assert!(
            (loaded[15] - free[15]).abs() > 0.5,
            "{} vs {}",
            loaded[15],
            free[15]
        );
    }
}
