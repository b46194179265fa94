//! Task-space IK on a reference configuration: one damped weighted-least-squares step per call,
//! `(λI + Σ wᵢ JᵢᵀJᵢ) v = Σ wᵢ Jᵢᵀ eᵢ`, over the 35 velocities, then `q ← q ⊕ v` with the step clamped.
//! Inequalities (pelvis height floor, knee plane) enter as tasks only while violated — the active-set view of
//! a QP whose constraints are few and rarely active. Stack-sized matrices; allocation-free.

use glam::{DMat3, DVec3};
use kino_robot::rot_log;
use nalgebra::{SMatrix, SVector};

use crate::model::{Jac, WholeBody, NQ, NV};

/// Task weights, measured to work in MuJoCo with the 29-DoF G1 (feet ≫ centre of mass > hands > posture).
#[derive(Debug, Clone, Copy)]
pub struct Weights {
    pub foot_pos: f64,
    pub foot_rot: f64,
    pub com: f64,
    pub pelvis_floor: f64,
    pub pelvis_tilt: f64,
    pub torso: f64,
    pub hand: f64,
    pub knee_plane: f64,
    pub damping: f64,
    /// Largest joint step per call, rad (0.02 rad at 500 Hz = 10 rad/s).
    pub max_step: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            foot_pos: 1000.0,
            foot_rot: 300.0,
            com: 100.0,
            pelvis_floor: 200.0,
            pelvis_tilt: 0.5,
            torso: 5.0,
            hand: 50.0,
            knee_plane: 200.0,
            damping: 0.05,
            max_step: 0.02,
        }
    }
}

/// What the reference should reach this tick (world frame).
#[derive(Debug, Clone, Copy)]
pub struct TaskTargets {
    /// Foot body poses to hold (where the feet stand).
    pub feet: [(DVec3, DMat3); 2],
    /// Centre of mass, horizontal.
    pub com_xy: [f64; 2],
    /// Pelvis height and its weight (low while reaching: the height follows from the hands and the floor).
    pub pelvis_z: f64,
    pub w_pelvis_z: f64,
    /// Hard floor of the pelvis height.
    pub pelvis_min_z: f64,
    /// Pelvis orientation (its roll and pitch are regularised towards it).
    pub pelvis_rot: DMat3,
    /// Torso orientation.
    pub torso_rot: DMat3,
    /// Wrist-centre targets, left then right; `None` leaves the arms to the posture task.
    pub wrists: Option<[DVec3; 2]>,
    /// Direction the hands point (their x axis), with its weight.
    pub hand_dir: DVec3,
    pub w_hand_dir: f64,
    /// Scale of both hand tasks (position and direction), 0–1.
    pub w_hands: f64,
    /// The knees stay behind the plane `n·p ≤ d` (n horizontal, unit), if any.
    pub knee_plane: Option<(DVec3, f64)>,
    /// Posture targets (SDK order) and weight.
    pub posture: [f64; 29],
    pub w_posture: f64,
}

/// The IK state: the reference configuration it integrates.
pub struct TaskIk {
    pub q: [f64; NQ],
    pub weights: Weights,
    h: SMatrix<f64, NV, NV>,
    g: SVector<f64, NV>,
    jp: Jac,
    jr: Jac,
}

impl TaskIk {
    pub fn new(q: [f64; NQ], weights: Weights) -> Self {
        Self {
            q,
            weights,
            h: SMatrix::zeros(),
            g: SVector::zeros(),
            jp: [DVec3::ZERO; NV],
            jr: [DVec3::ZERO; NV],
        }
    }

    fn add_rows(&mut self, j: &Jac, rows: &[usize], e: DVec3, w: f64) {
        for &r in rows {
            for a in 0..NV {
                let ja = j[a][r];
                if ja == 0.0 {
                    continue;
                }
                self.g[a] += w * ja * e[r];
                for (b, jb) in j.iter().enumerate().skip(a) {
                    self.h[(a, b)] += w * ja * jb[r];
                }
            }
        }
    }

    /// One IK step towards `t`; returns the joint step taken (rad, largest component).
    pub fn step(&mut self, wb: &mut WholeBody, t: &TaskTargets) -> f64 {
        let w = self.weights;
        wb.forward(&self.q);
        self.h.fill(0.0);
        self.g.fill(0.0);
        const XYZ: [usize; 3] = [0, 1, 2];
        let (mut jp, mut jr) = (self.jp, self.jr);

        for s in 0..2 {
            let b = wb.frames.feet[s];
            let p = wb.body_pos(b);
            wb.point_jacobian(b, p, &mut jp, &mut jr);
            self.add_rows(&jp, &XYZ, t.feet[s].0 - p, w.foot_pos);
            let e = rot_log(t.feet[s].1 * wb.body_rot(b).transpose());
            self.add_rows(&jr, &XYZ, e, w.foot_rot);
        }

        let c = wb.com();
        wb.com_jacobian(&mut jp);
        let ec = DVec3::new(t.com_xy[0] - c.x, t.com_xy[1] - c.y, 0.0);
        self.add_rows(&jp, &[0, 1], ec, w.com);

        let pb = wb.frames.pelvis;
        let pp = wb.body_pos(pb);
        wb.point_jacobian(pb, pp, &mut jp, &mut jr);
        self.add_rows(&jp, &[2], DVec3::Z * (t.pelvis_z - pp.z), t.w_pelvis_z);
        if pp.z < t.pelvis_min_z {
            self.add_rows(
                &jp,
                &[2],
                DVec3::Z * (t.pelvis_min_z - pp.z),
                w.pelvis_floor,
            );
        }
        let ep = rot_log(t.pelvis_rot * wb.body_rot(pb).transpose());
        self.add_rows(&jr, &[0, 1], ep, w.pelvis_tilt);

        let tb = wb.frames.torso;
        let tp = wb.body_pos(tb);
        wb.point_jacobian(tb, tp, &mut jp, &mut jr);
        let et = rot_log(t.torso_rot * wb.body_rot(tb).transpose());
        self.add_rows(&jr, &XYZ, et, w.torso);

        if let Some(wrists) = t.wrists.filter(|_| t.w_hands > 0.0) {
            for (s, target) in wrists.iter().enumerate() {
                let b = wb.frames.wrists[s];
                let p = wb.body_pos(b);
                wb.point_jacobian(b, p, &mut jp, &mut jr);
                self.add_rows(&jp, &XYZ, *target - p, w.hand * t.w_hands);
                let x = wb.palm_rot(s).col(0);
                self.add_rows(&jr, &XYZ, x.cross(t.hand_dir), t.w_hand_dir * t.w_hands);
            }
        }

        if let Some((n, d)) = t.knee_plane {
            for s in 0..2 {
                let b = wb.frames.knees[s];
                let p = wb.body_pos(b);
                let viol = n.dot(p) - d;
                if viol > 0.0 {
                    wb.point_jacobian(b, p, &mut jp, &mut jr);
                    // Project the Jacobian on n: one row.
                    let mut jn = [DVec3::ZERO; NV];
                    for k in 0..NV {
                        jn[k] = DVec3::new(n.dot(jp[k]), 0.0, 0.0);
                    }
                    self.add_rows(&jn, &[0], DVec3::X * -viol, w.knee_plane);
                }
            }
        }

        for j in 0..29 {
            let k = 6 + j;
            self.h[(k, k)] += t.w_posture;
            self.g[k] += t.w_posture * (t.posture[j] - self.q[7 + j]);
        }
        for k in 0..NV {
            self.h[(k, k)] += w.damping;
            for l in 0..k {
                self.h[(k, l)] = self.h[(l, k)];
            }
        }
        self.jp = jp;
        self.jr = jr;

        let h = self.h;
        let Some(ch) = h.cholesky() else {
            return 0.0;
        };
        let v = ch.solve(&self.g);
        let mut vmax = 0.0f64;
        for k in 6..NV {
            vmax = vmax.max(v[k].abs());
        }
        let scale = if vmax > w.max_step {
            w.max_step / vmax
        } else {
            1.0
        };
        let mut step = [0.0; NV];
        for k in 0..NV {
            step[k] = v[k] * scale;
        }
        wb.integrate(&mut self.q, &step);
        for j in 0..29 {
            let (lo, hi) = wb.limits(j);
            self.q[7 + j] = self.q[7 + j].clamp(lo + 0.02, hi - 0.02);
        }
        vmax * scale
    }
}
