//! Whole-body IK on the floating-base model: damped least squares (Levenberg–Marquardt) with MuJoCo's
//! generalised-position integration, and the same step as a QP under joint-limit and step-size constraints
//! (solved with clarabel, like mink's differential IK).
//!
//! Each iteration linearises every task, e ≈ J Δv, and takes the step minimising
//! Σ_tasks ‖W^{1/2}(J Δv − e)‖² + w_post ‖Δq − (q_ref − q)‖² + λ ‖Δv‖², λ = λ₀ + E (E = weighted squared error:
//! large steps are damped far from the solution, Gauss–Newton near it). DLS solves it unconstrained, fixes
//! joints the step would push past a limit at that limit and re-solves for the others (the clamping loop), then
//! shortens the step to the step limits; QP solves it subject to lower ≤ q + Δq ≤ upper and |Δv_k| ≤ step limit
//! exactly, so a target near a limit slides along it instead of being clamped. A failed attempt is restarted
//! from the initial guess moved towards a seeded random configuration (local minima with joints pinned at
//! limits are the common failure on random whole-body targets).
//! The constraints are a box, so when the unconstrained optimum lies inside the box it *is* the QP optimum
//! (KKT holds with zero multipliers); the QP path then skips clarabel and reports the skip in `qp_solves`.

use glam::{DMat3, DVec3};
use kino_robot::{rot_log, Frame, Kinematics, Model};
use nalgebra::{DMatrix, DVector};

/// Which solver takes the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Dls,
    Qp,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        match s {
            "dls" => Ok(Method::Dls),
            "qp" => Ok(Method::Qp),
            _ => Err(format!("unknown IK method {s:?} (dls, qp)")),
        }
    }
}

/// What a task asks of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskKind {
    /// World position, with one weight per world axis (0 leaves that axis free).
    Position { target: DVec3, weight: DVec3 },
    /// World orientation.
    Orientation { target: DMat3, weight: f64 },
}

/// One IK task.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    pub name: String,
    pub frame: Frame,
    pub kind: TaskKind,
    /// Convergence tolerance on the task's error (m or rad); `None` makes the task soft: minimised, reported,
    /// never a reason to refuse.
    pub tol: Option<f64>,
}

impl Task {
    pub fn position(
        name: &str,
        frame: Frame,
        target: DVec3,
        weight: DVec3,
        tol: Option<f64>,
    ) -> Task {
        Task {
            name: name.into(),
            frame,
            kind: TaskKind::Position { target, weight },
            tol,
        }
    }
    pub fn orientation(
        name: &str,
        frame: Frame,
        target: DMat3,
        weight: f64,
        tol: Option<f64>,
    ) -> Task {
        Task {
            name: name.into(),
            frame,
            kind: TaskKind::Orientation { target, weight },
            tol,
        }
    }
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    pub method: Method,
    pub max_iter: usize,
    /// Stop as soon as every task with a tolerance is within it.
    pub stop_early: bool,
    /// λ₀ of the damping.
    pub damping: f64,
    /// Largest joint step per iteration, rad.
    pub max_joint_step: f64,
    /// Largest root translation (m) / rotation (rad) component per iteration.
    pub max_root_step: f64,
    /// Weight of the pull towards the reference posture (joint space, per rad²).
    pub posture_weight: f64,
    /// Further attempts after a failed one, each from the initial guess moved further towards a random
    /// (seeded, reproducible) configuration inside the limits.
    pub restarts: usize,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            method: Method::Dls,
            max_iter: 100,
            stop_early: true,
            damping: 1e-6,
            max_joint_step: 0.5,
            max_root_step: 0.2,
            posture_weight: 1e-5,
            restarts: 3,
        }
    }
}

/// The final error of one task.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TaskResidual {
    pub name: String,
    /// Error norm over the weighted axes, m (position) or rad (orientation).
    pub error: f64,
    pub tol: Option<f64>,
}

impl TaskResidual {
    pub fn within_tol(&self) -> bool {
        self.tol.is_none_or(|t| self.error <= t)
    }
}

/// How a solve went.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IkReport {
    pub method: Method,
    pub iterations: usize,
    pub converged: bool,
    pub residuals: Vec<TaskResidual>,
    /// Iterations whose step needed clarabel (the box constraints were active).
    pub qp_solves: usize,
    /// Restarts it took (0: the first attempt converged).
    pub restarts: usize,
}

/// Why IK gave no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error("targets unreachable within tolerance after {iterations} iterations: {}", fmt_residuals(.residuals))]
    Unreachable {
        iterations: usize,
        residuals: Vec<TaskResidual>,
    },
    #[error("non-finite input: {0}")]
    NonFinite(String),
    #[error("{what}: expected length {expected}, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("QP step failed at iteration {iteration}: clarabel status {status}")]
    Qp { iteration: usize, status: String },
}

pub(crate) fn fmt_residuals(r: &[TaskResidual]) -> String {
    r.iter()
        .map(|t| match t.tol {
            Some(tol) => format!("{} {:.4} (tol {:.4})", t.name, t.error, tol),
            None => format!("{} {:.4}", t.name, t.error),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// An IK solver for one model with all its buffers preallocated.
#[derive(Debug, Clone)]
pub struct IkSolver {
    model: Model,
    kin: Kinematics,
    jp: Vec<DVec3>,
    jr: Vec<DVec3>,
    h: DMatrix<f64>,
    h_orig: DMatrix<f64>,
    g_work: DVector<f64>,
    fixed: Vec<bool>,
    fixed_dv: Vec<f64>,
    g: DVector<f64>,
    dv: DVector<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    errors: Vec<f64>,
}

impl IkSolver {
    pub fn new(model: Model) -> IkSolver {
        let nv = model.nv();
        IkSolver {
            kin: model.kinematics(),
            jp: vec![DVec3::ZERO; nv],
            jr: vec![DVec3::ZERO; nv],
            h: DMatrix::zeros(nv, nv),
            h_orig: DMatrix::zeros(nv, nv),
            g_work: DVector::zeros(nv),
            fixed: vec![false; nv],
            fixed_dv: vec![0.0; nv],
            g: DVector::zeros(nv),
            dv: DVector::zeros(nv),
            lo: vec![0.0; nv],
            hi: vec![0.0; nv],
            errors: Vec::new(),
            model,
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// FK of the last evaluated configuration.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// Solves in place from `qpos` (the initial guess, clamped into the joint limits first). `posture` is the
    /// reference joint configuration (length = joints), defaulting to the initial one.
    pub fn solve(
        &mut self,
        qpos: &mut [f64],
        tasks: &[Task],
        posture: Option<&[f64]>,
        opts: &IkOptions,
    ) -> Result<IkReport, IkError> {
        let (nq, nj) = (self.model.nq(), self.model.joints.len());
        if qpos.len() != nq {
            return Err(IkError::Length {
                what: "qpos",
                expected: nq,
                got: qpos.len(),
            });
        }
        if let Some(p) = posture {
            if p.len() != nj {
                return Err(IkError::Length {
                    what: "posture",
                    expected: nj,
                    got: p.len(),
                });
            }
            if p.iter().any(|v| !v.is_finite()) {
                return Err(IkError::NonFinite("posture".into()));
            }
        }
        if qpos.iter().any(|v| !v.is_finite()) {
            return Err(IkError::NonFinite("initial qpos".into()));
        }
        for t in tasks {
            let finite = match t.kind {
                TaskKind::Position { target, weight } => target.is_finite() && weight.is_finite(),
                TaskKind::Orientation { target, weight } => {
                    target.is_finite() && weight.is_finite()
                }
            };
            if !finite {
                return Err(IkError::NonFinite(format!("task {}", t.name)));
            }
        }
        self.clamp_to_limits(qpos);
        let reference: Vec<f64> = match posture {
            Some(p) => p.to_vec(),
            None => qpos[7..].to_vec(),
        };
        self.errors.resize(tasks.len(), 0.0);
        let initial = qpos.to_vec();
        // Seeded, so restarts are reproducible.
        let mut rng = <rand_pcg::Pcg64 as rand::SeedableRng>::seed_from_u64(0x6b69_6e6f);
        let mut total = 0;
        let mut qp_solves = 0;
        // Best failed attempt: (score, qpos, errors).
        let mut best: Option<(f64, Vec<f64>, Vec<f64>)> = None;
        for attempt in 0..=opts.restarts {
            if attempt > 0 {
                // Restart from the initial guess moved part of the way towards a random configuration inside
                // the limits (further on each restart): escapes local minima where joints pin at limits.
                qpos.copy_from_slice(&initial);
                let frac = 0.5 * attempt as f64 / opts.restarts as f64;
                for j in &self.model.joints {
                    if j.lower.is_finite() && j.upper.is_finite() {
                        let u =
                            j.lower + (j.upper - j.lower) * rand::RngExt::random::<f64>(&mut rng);
                        qpos[j.qpos] += (u - qpos[j.qpos]) * frac;
                    }
                }
            }
            let (done, iters) = self.iterate(qpos, tasks, &reference, opts, &mut qp_solves)?;
            total += iters;
            let residuals = || -> Vec<TaskResidual> {
                tasks
                    .iter()
                    .zip(&self.errors)
                    .map(|(t, &e)| TaskResidual {
                        name: t.name.clone(),
                        error: e,
                        tol: t.tol,
                    })
                    .collect()
            };
            if done {
                return Ok(IkReport {
                    method: opts.method,
                    iterations: total,
                    converged: true,
                    residuals: residuals(),
                    qp_solves,
                    restarts: attempt,
                });
            }
            let score = tasks
                .iter()
                .zip(&self.errors)
                .filter_map(|(t, &e)| t.tol.map(|tol| e / tol.max(1e-12)))
                .fold(0.0, f64::max);
            if best.as_ref().is_none_or(|b| score < b.0) {
                best = Some((score, qpos.to_vec(), self.errors.clone()));
            }
        }
        let (_, q, errors) = best.expect("at least one attempt");
        qpos.copy_from_slice(&q);
        let residuals = tasks
            .iter()
            .zip(&errors)
            .map(|(t, &e)| TaskResidual {
                name: t.name.clone(),
                error: e,
                tol: t.tol,
            })
            .collect();
        Err(IkError::Unreachable {
            iterations: total,
            residuals,
        })
    }

    /// One attempt: iterates until converged (with `stop_early`) or `max_iter`; returns (converged, steps).
    fn iterate(
        &mut self,
        qpos: &mut [f64],
        tasks: &[Task],
        reference: &[f64],
        opts: &IkOptions,
        qp_solves: &mut usize,
    ) -> Result<(bool, usize), IkError> {
        let nv = self.model.nv();
        let mut iterations = 0;
        loop {
            self.model.forward(qpos, &mut self.kin);
            let energy = self.evaluate(tasks);
            let done = tasks
                .iter()
                .zip(&self.errors)
                .all(|(t, &e)| t.tol.is_none_or(|tol| e <= tol));
            if (done && opts.stop_early) || iterations >= opts.max_iter {
                return Ok((done, iterations));
            }
            self.assemble(qpos, tasks, reference, opts, energy);
            self.h_orig.copy_from(&self.h);
            self.solve_unconstrained();
            match opts.method {
                Method::Dls => {
                    self.clamping_loop(qpos);
                    self.scale_step(opts);
                }
                Method::Qp => {
                    self.box_bounds(qpos, opts);
                    let inside =
                        (0..nv).all(|k| self.dv[k] >= self.lo[k] && self.dv[k] <= self.hi[k]);
                    if !inside {
                        self.solve_qp(iterations)?;
                        *qp_solves += 1;
                    }
                }
            }
            self.model.integrate(qpos, self.dv.as_slice(), 1.0);
            self.clamp_to_limits(qpos);
            iterations += 1;
        }
    }

    /// DLS with joint limits (the "clamping loop"): joints the step would push past a limit are fixed at that
    /// limit and the rest of the step is solved again without them, a few passes at most.
    fn clamping_loop(&mut self, qpos: &[f64]) {
        let nv = self.model.nv();
        self.fixed.fill(false);
        for _ in 0..8 {
            let mut clamped = false;
            for j in &self.model.joints {
                let (q, d) = (qpos[j.qpos], self.dv[j.dof]);
                if !self.fixed[j.dof] && (q + d > j.upper || q + d < j.lower) {
                    self.fixed[j.dof] = true;
                    self.fixed_dv[j.dof] = (q + d).clamp(j.lower, j.upper) - q;
                    clamped = true;
                }
            }
            if !clamped {
                return;
            }
            // Reduced system: fixed columns move to the right-hand side; their rows become Δv_c = fixed value.
            self.h.copy_from(&self.h_orig);
            self.g_work.copy_from(&self.g);
            for c in (0..nv).filter(|&c| self.fixed[c]) {
                let f = self.fixed_dv[c];
                for r in 0..nv {
                    self.g_work[r] -= self.h_orig[(r, c)] * f;
                }
            }
            for c in (0..nv).filter(|&c| self.fixed[c]) {
                for r in 0..nv {
                    self.h[(r, c)] = 0.0;
                    self.h[(c, r)] = 0.0;
                }
                self.h[(c, c)] = 1.0;
                self.g_work[c] = self.fixed_dv[c];
            }
            self.dv.copy_from(&self.g_work);
            self.cholesky_solve_dv();
        }
    }

    /// Task errors into `self.errors`; returns the weighted squared error E.
    fn evaluate(&mut self, tasks: &[Task]) -> f64 {
        let mut energy = 0.0;
        for (t, err) in tasks.iter().zip(self.errors.iter_mut()) {
            let (p, r) = self.model.frame_pose(&self.kin, t.frame);
            match t.kind {
                TaskKind::Position { target, weight } => {
                    let e = target - p;
                    let mask = DVec3::select(weight.cmpgt(DVec3::ZERO), DVec3::ONE, DVec3::ZERO);
                    *err = (e * mask).length();
                    energy += (e * e * weight).element_sum();
                }
                TaskKind::Orientation { target, weight } => {
                    let e = rot_log(target * r.transpose());
                    *err = e.length();
                    energy += weight * e.length_squared();
                }
            }
        }
        energy
    }

    /// H = Σ Jᵀ W J + posture + λ I and g = Σ Jᵀ W e + posture pull, over each task's kinematic chain only.
    fn assemble(
        &mut self,
        qpos: &[f64],
        tasks: &[Task],
        reference: &[f64],
        opts: &IkOptions,
        energy: f64,
    ) {
        self.h.fill(0.0);
        self.g.fill(0.0);
        for t in tasks {
            let body = self.model.frame_body(t.frame);
            let (p, r) = self.model.frame_pose(&self.kin, t.frame);
            let (jac, e, w) = match t.kind {
                TaskKind::Position { target, weight } => {
                    self.model
                        .jacobian_point(&self.kin, body, p, &mut self.jp, &mut []);
                    (&self.jp, target - p, weight)
                }
                TaskKind::Orientation { target, weight } => {
                    self.model
                        .jacobian_point(&self.kin, body, p, &mut [], &mut self.jr);
                    (
                        &self.jr,
                        rot_log(target * r.transpose()),
                        DVec3::splat(weight),
                    )
                }
            };
            let chain = self.model.chain(body);
            for (ia, &a) in chain.iter().enumerate() {
                let wa = jac[a] * w;
                self.g[a] += wa.dot(e);
                for &b in &chain[ia..] {
                    let v = wa.dot(jac[b]);
                    self.h[(a, b)] += v;
                }
            }
        }
        for (k, j) in self.model.joints.iter().enumerate() {
            self.h[(j.dof, j.dof)] += opts.posture_weight;
            self.g[j.dof] += opts.posture_weight * (reference[k] - qpos[j.qpos]);
        }
        let lambda = opts.damping + energy;
        let nv = self.model.nv();
        for a in 0..nv {
            self.h[(a, a)] += lambda;
            // Chains are listed root-first, so the filled triangle is a ≤ b; mirror it.
            for b in (a + 1)..nv {
                let v = self.h[(a, b)] + self.h[(b, a)];
                self.h[(a, b)] = v;
                self.h[(b, a)] = v;
            }
        }
    }

    /// dv = H⁻¹ g by Cholesky, reusing H's storage (no allocation).
    fn solve_unconstrained(&mut self) {
        self.dv.copy_from(&self.g);
        self.cholesky_solve_dv();
    }

    /// dv ← H⁻¹ dv; H is overwritten by its factor.
    fn cholesky_solve_dv(&mut self) {
        let h = std::mem::replace(&mut self.h, DMatrix::zeros(0, 0));
        match nalgebra::linalg::Cholesky::new(h) {
            Some(chol) => {
                chol.solve_mut(&mut self.dv);
                self.h = chol.unpack();
            }
            None => {
                // H = JᵀWJ + λI with λ > 0 is positive definite; only non-finite data lands here.
                let nv = self.model.nv();
                self.h = DMatrix::zeros(nv, nv);
                self.dv.fill(0.0);
            }
        }
    }

    /// DLS: shrink the whole step so no component exceeds its step limit (keeps the direction).
    fn scale_step(&mut self, opts: &IkOptions) {
        let mut s: f64 = 1.0;
        for k in 0..self.model.nv() {
            let lim = if k < 6 {
                opts.max_root_step
            } else {
                opts.max_joint_step
            };
            let a = self.dv[k].abs();
            if a > lim {
                s = s.min(lim / a);
            }
        }
        if s < 1.0 {
            self.dv *= s;
        }
    }

    fn box_bounds(&mut self, qpos: &[f64], opts: &IkOptions) {
        for k in 0..6 {
            self.lo[k] = -opts.max_root_step;
            self.hi[k] = opts.max_root_step;
        }
        for j in &self.model.joints {
            let q = qpos[j.qpos];
            self.lo[j.dof] = (j.lower - q).max(-opts.max_joint_step);
            self.hi[j.dof] = (j.upper - q).min(opts.max_joint_step);
        }
    }

    /// min ½ Δvᵀ H Δv − gᵀ Δv  s.t.  lo ≤ Δv ≤ hi, with clarabel.
    fn solve_qp(&mut self, iteration: usize) -> Result<(), IkError> {
        use clarabel::algebra::CscMatrix;
        use clarabel::solver::{
            DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
        };
        let nv = self.model.nv();
        // Upper triangle of H in CSC.
        let mut colptr = Vec::with_capacity(nv + 1);
        let mut rowval = Vec::with_capacity(nv * (nv + 1) / 2);
        let mut nzval = Vec::with_capacity(nv * (nv + 1) / 2);
        colptr.push(0);
        for c in 0..nv {
            for r in 0..=c {
                let v = self.h_orig[(r, c)];
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(nv, nv, colptr, rowval, nzval);
        let q: Vec<f64> = self.g.iter().map(|v| -v).collect();
        // A = [I; −I], b = [hi; −lo]: Δv ≤ hi and −Δv ≤ −lo.
        let a = CscMatrix::new(
            2 * nv,
            nv,
            (0..=nv).map(|c| 2 * c).collect(),
            (0..nv).flat_map(|c| [c, nv + c]).collect(),
            (0..nv).flat_map(|_| [1.0, -1.0]).collect(),
        );
        let b: Vec<f64> = self
            .hi
            .iter()
            .copied()
            .chain(self.lo.iter().map(|v| -v))
            .collect();
        let cones = [SupportedConeT::NonnegativeConeT(2 * nv)];
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(100)
            .build()
            .map_err(|e| IkError::Qp {
                iteration,
                status: format!("settings: {e:?}"),
            })?;
        let mut solver =
            DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| IkError::Qp {
                iteration,
                status: format!("setup: {e:?}"),
            })?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            s => {
                return Err(IkError::Qp {
                    iteration,
                    status: format!("{s:?}"),
                })
            }
        }
        for k in 0..nv {
            // Interior-point solutions sit within ~1e-9 of the box; keep them exactly inside.
            self.dv[k] = solver.solution.x[k].clamp(self.lo[k], self.hi[k]);
        }
        Ok(())
    }

    fn clamp_to_limits(&self, qpos: &mut [f64]) {
        // Also the guard of both methods against rounding at the limits.
        for j in &self.model.joints {
            qpos[j.qpos] = qpos[j.qpos].clamp(j.lower, j.upper);
        }
    }
}
