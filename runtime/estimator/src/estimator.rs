//! The base-state estimator: checks each sample, runs the leg kinematics, detects contact, and drives the
//! [`Kf`](crate::filter::Kf). Every workspace is allocated in [`Estimator::from_description`];
//! [`Estimator::update`] allocates nothing.
//!
//! The filter estimates the IMU point, not the pelvis origin: the accelerometer measures the acceleration of the
//! point it sits on (9.6 cm from the pelvis origin on the G1), and at that point no lever-arm term (angular
//! acceleration × offset, which would need the differentiated gyro) enters the process model. The pelvis pose
//! and velocity are derived from it exactly on output.
//!
//! Orientation is the IMU's own quaternion, used directly (its yaw drifts with the gyro's bias: nothing here
//! observes yaw). Contact comes from kinematics (the G1 reports no foot force): the lower foot is in contact;
//! the other one too when it is within a height band of the lower one and the two feet move together (their
//! relative velocity, which does not depend on the base, is small). A caller that knows better (a gait phase,
//! a force sensor) passes contact in the sample.
//!
//! A foot in contact is taken to stand still at its lower end while it rolls (heel strike, toe-off) and at the
//! sole site while flat; its velocity measurement is trusted gradually over the first 0.1 s after touchdown (the
//! sole still moves while it loads) and skipped when its innovation is implausible (a slip, a wrong contact).
//! Measured on the MuJoCo walk (`kino bench estimator`, seed 1; velocity RMSE 0.0140 m/s with all three): without
//! the gate 0.0177, without the ramp 0.0219, without all three 0.0856; the rolling contact point alone changes
//! little once the other two are on (0.0142 with the sole site only).

use crate::filter::{Kf, ProcessNoise, Vec3, FOOT, P, V};
use glam::{DMat3, DQuat, DVec3};
use ipc_schemas::RobotState;
use kino_robot::{quat_wxyz, Description, Frame, Kinematics, Model, NUM_JOINTS};

/// Errors of construction.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EstimatorError {
    #[error(transparent)]
    Model(#[from] kino_robot::ModelError),
    #[error("joint {0:?} of the legs is not a G1 joint")]
    Joint(String),
    #[error("frame {0:?} must be a site")]
    NotASite(String),
    #[error("invalid configuration: {0}")]
    Config(String),
}

/// Why a sample did not reach the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Rejection {
    #[error("a field is not finite")]
    NonFinite,
    #[error("a field is outside the sensor's range (or the quaternion is not a unit one)")]
    Implausible,
    #[error("the sample is not newer than the last one (stale or out of order)")]
    Stale,
}

/// Kinematic contact detection.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactConfig {
    /// The higher foot joins the lower one in contact below this height above it, m ...
    pub height_on_m: f64,
    /// ... and while the two feet's relative speed is below this, m/s.
    pub speed_on_mps: f64,
    /// Double support ends above these (hysteresis).
    pub height_off_m: f64,
    pub speed_off_mps: f64,
}

/// Noise and limits of the filter. The defaults were tuned on the MuJoCo walk with the simulated MEMS IMU
/// (`kino bench estimator`, seed 1; seeds 2–5 checked after); the measurement variances are smaller than
/// legged_control's defaults (foot position 0.005, foot velocity 0.1, foot height 0.01 there), the process noise
/// is per second as there.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EstimatorConfig {
    pub gravity: f64,
    /// Height of the (flat) ground in the world frame, m.
    pub ground_height_m: f64,
    /// Process noise, variance per second: IMU point position, velocity (accelerometer noise and bias, tilt
    /// error), a foot in contact (slip), a foot in the air.
    pub q_pos: f64,
    pub q_vel: f64,
    pub q_foot_stance: f64,
    pub q_foot_swing: f64,
    /// Measurement variances: foot position from kinematics (m²), base velocity from a foot in contact
    /// ((m/s)²), foot height on the ground (m²).
    pub r_foot_pos: f64,
    pub r_foot_vel: f64,
    pub r_foot_height: f64,
    /// A foot's velocity (and height) measurement is skipped when its normalised innovation squared exceeds
    /// this (a foot that slips or is wrongly taken for in contact); `f64::INFINITY` turns gating off.
    pub velocity_gate: f64,
    /// A foot just down is still moving (the sole's compliance, the impact): its velocity and height
    /// measurements are trusted from 0 to fully over this long after touchdown, their variance scaled by
    /// `1 + (1 − trust)·suspect` (the MIT Cheetah's estimator ramps its trust over the first and last 20 % of the
    /// scheduled stance with a factor of 100: Cheetah-Software, `PositionVelocityEstimator.cpp`, read at
    /// c71c5a1; without a gait schedule only the touchdown end is known here).
    pub touchdown_ramp_s: f64,
    pub suspect: f64,
    /// After this many updates with every contact foot gated, the measurements are taken anyway (the state
    /// itself may be what is wrong).
    pub max_gated_updates: u32,
    pub contact: ContactConfig,
    /// The sole around the sole site: heel and toe distances from it along the foot's x axis, m. A foot that
    /// rolls (heel strike, toe-off) stands still at its lower end, not at the sole's middle; below `flat_tol_m`
    /// of height difference between heel and toe the foot counts as flat.
    pub sole_heel_m: f64,
    pub sole_toe_m: f64,
    pub flat_tol_m: f64,
    /// A longer gap between samples is integrated as this long, s.
    pub max_dt_s: f64,
    /// Sensor ranges: |accelerometer| m/s², |gyro| rad/s, |joint rate| rad/s.
    pub max_accel: f64,
    pub max_gyro: f64,
    pub max_joint_rate: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            gravity: 9.81,
            ground_height_m: 0.0,
            q_pos: 1e-4,
            q_vel: 0.02,
            q_foot_stance: 1e-4,
            q_foot_swing: 10.0,
            r_foot_pos: 1e-4,
            r_foot_vel: 0.0025,
            r_foot_height: 1e-4,
            velocity_gate: 9.0,
            touchdown_ramp_s: 0.1,
            suspect: 100.0,
            max_gated_updates: 50,
            contact: ContactConfig {
                height_on_m: 0.02,
                speed_on_mps: 0.3,
                height_off_m: 0.03,
                speed_off_mps: 0.5,
            },
            // The G1's sole in g1_mjlab_nomesh.xml (foot capsules from x = −0.054 to 0.132 in the ankle roll link;
            // the sole site at x = 0.04).
            sole_heel_m: 0.094,
            sole_toe_m: 0.092,
            flat_tol_m: 0.001,
            max_dt_s: 0.02,
            max_accel: 16.0 * 9.81,
            max_gyro: 35.0,
            max_joint_rate: 100.0,
        }
    }
}

impl EstimatorConfig {
    fn validate(&self) -> Result<(), EstimatorError> {
        let pos = [
            ("gravity", self.gravity),
            ("q_pos", self.q_pos),
            ("q_vel", self.q_vel),
            ("q_foot_stance", self.q_foot_stance),
            ("q_foot_swing", self.q_foot_swing),
            ("r_foot_pos", self.r_foot_pos),
            ("r_foot_vel", self.r_foot_vel),
            ("r_foot_height", self.r_foot_height),
            ("max_dt_s", self.max_dt_s),
            ("touchdown_ramp_s", self.touchdown_ramp_s),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(EstimatorError::Config(format!(
                    "{name} must be positive and finite, got {v}"
                )));
            }
        }
        if self.velocity_gate.is_nan() || self.velocity_gate <= 0.0 {
            return Err(EstimatorError::Config("velocity_gate must be > 0".into()));
        }
        let non_negative = [
            ("suspect", self.suspect),
            ("sole_heel_m", self.sole_heel_m),
            ("sole_toe_m", self.sole_toe_m),
            ("flat_tol_m", self.flat_tol_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EstimatorError::Config(format!(
                    "{name} must be ≥ 0 and finite, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// One sensor sample: what the G1 reports in a LowState.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Sample time on the source's clock, s (physics time in simulation, the robot's tick on the G1): strictly
    /// increasing; a sample not newer than the last is stale.
    pub time_s: f64,
    /// IMU orientation, world ← IMU, w x y z.
    pub imu_quat: [f64; 4],
    /// Gyro, IMU frame, rad/s.
    pub gyro: [f64; 3],
    /// Accelerometer (specific force: reads +g upward at rest), IMU frame, m/s².
    pub accel: [f64; 3],
    /// Joint angles and rates, SDK order.
    pub q: [f64; NUM_JOINTS],
    pub dq: [f64; NUM_JOINTS],
    /// Contact (left, right) when the caller knows it; None: detected from kinematics.
    pub contact: Option<[bool; 2]>,
}

impl Sample {
    /// The sensing fields of a robot state (pelvis IMU, encoders), at `time_s`.
    pub fn from_robot_state(s: &RobotState, time_s: f64) -> Sample {
        let f = |a: &[f32]| -> [f64; 3] { [a[0] as f64, a[1] as f64, a[2] as f64] };
        Sample {
            time_s,
            imu_quat: s.imu_quat.map(f64::from),
            gyro: f(&s.base_ang_vel),
            accel: f(&s.accel),
            q: s.q.map(f64::from),
            dq: s.dq.map(f64::from),
            contact: None,
        }
    }
}

/// The estimate after the last update.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Estimate {
    /// True when the last sample was accepted (false before the first and after a rejected one: the fields then
    /// hold the last good estimate, of `time_s`).
    pub valid: bool,
    /// Time of the sample the estimate is of, s.
    pub time_s: f64,
    /// Pelvis (root) position, world, m.
    pub root_pos: [f64; 3],
    /// Pelvis orientation, world ← pelvis, w x y z (the IMU's, through the IMU's mounting).
    pub root_quat: [f64; 4],
    /// Pelvis linear velocity, pelvis frame / world frame, m/s.
    pub base_lin_vel: [f64; 3],
    pub base_lin_vel_world: [f64; 3],
    /// Covariance diagonal: position (world, m²), velocity (pelvis frame, (m/s)²).
    pub pos_var: [f64; 3],
    pub vel_var: [f64; 3],
    /// Contact used in the update (left, right).
    pub foot_contact: [bool; 2],
    /// Foot (sole site) positions in the filter, world, m.
    pub foot_pos: [[f64; 3]; 2],
}

impl Estimate {
    /// Writes the estimate into a robot state: root pose, base velocity, foot contacts, and the flag
    /// [`ESTIMATED`](ipc_schemas::state_flags::ESTIMATED) (ground truth's flag cleared) when valid; an invalid
    /// estimate clears the flag and leaves the fields as they are.
    pub fn write_to(&self, s: &mut RobotState) {
        use ipc_schemas::state_flags::{ESTIMATED, GROUND_TRUTH};
        if !self.valid {
            s.flags &= !ESTIMATED;
            return;
        }
        s.root_pos = self.root_pos.map(|v| v as f32);
        s.root_quat = self.root_quat.map(|v| v as f32);
        s.base_lin_vel = self.base_lin_vel.map(|v| v as f32);
        s.foot_contact = self.foot_contact.map(u8::from);
        s.flags = (s.flags & !GROUND_TRUTH) | ESTIMATED;
    }
}

/// What happened to the samples so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Counters {
    pub accepted: u64,
    pub non_finite: u64,
    pub implausible: u64,
    pub stale: u64,
    /// Gaps longer than `max_dt_s`.
    pub gaps: u64,
    /// Foot velocity measurements skipped by the gate.
    pub gated: u64,
}

/// The estimator for one robot.
pub struct Estimator {
    cfg: EstimatorConfig,
    model: Model,
    kin: Kinematics,
    jac: Vec<DVec3>,
    jac_rot: Vec<DVec3>,
    qpos: Vec<f64>,
    /// SDK index of each model joint.
    sdk: Vec<usize>,
    feet: [Frame; 2],
    /// IMU site: position in the pelvis frame, and pelvis ← IMU rotation.
    imu_pos: DVec3,
    imu_rot: DQuat,
    kf: Kf,
    initialised: bool,
    init_xy: [f64; 2],
    last_time_s: f64,
    double_support: bool,
    /// Time each foot has been in contact, s.
    stance_s: [f64; 2],
    gated_run: u32,
    estimate: Estimate,
    counters: Counters,
}

fn nv(v: DVec3) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

fn gv(v: &Vec3) -> DVec3 {
    DVec3::new(v[0], v[1], v[2])
}

fn site(model: &Model, name: &str) -> Result<usize, EstimatorError> {
    match model.frame(name)? {
        Frame::Site(s) => Ok(s),
        Frame::Body(_) => Err(EstimatorError::NotASite(name.into())),
    }
}

/// Kinematics of one sample, world-aligned (rotated by the pelvis orientation), relative to the IMU point.
struct LegKinematics {
    /// Sole site − IMU point.
    rel: [DVec3; 2],
    /// Height of the foot's lowest point (heel, sole site or toe) relative to the IMU point.
    low_z: [f64; 2],
    /// The point a foot in contact stands still on (its lower end when it rolls, else the sole site): its
    /// velocity relative to the IMU point (from the rotation and the joint rates), and its height above the sole
    /// site.
    pivot_vel: [DVec3; 2],
    pivot_dz: [f64; 2],
}

impl Estimator {
    /// The shipped G1 description (sites `imu_in_pelvis`, `left_foot`, `right_foot`).
    pub fn g1(cfg: EstimatorConfig) -> Result<Self, EstimatorError> {
        Self::from_description(&Description::g1(), cfg)
    }

    /// Builds the estimator's model from a robot description: the root body and the bodies on the way to the
    /// IMU and sole sites (the legs), with those sites. The FK is kino_robot's; trimming the tree to the legs
    /// halves its cost. The root must carry the IMU site; every joint kept must be a G1 joint (SDK order).
    pub fn from_description(d: &Description, cfg: EstimatorConfig) -> Result<Self, EstimatorError> {
        cfg.validate()?;
        const SITES: [&str; 3] = ["imu_in_pelvis", "left_foot", "right_foot"];
        let mut keep: Vec<&str> = Vec::new();
        for name in SITES {
            let site = d
                .sites
                .iter()
                .find(|s| s.name == name)
                .ok_or_else(|| kino_robot::ModelError::UnknownFrame(name.into()))?;
            let mut body = site.body.as_str();
            while !keep.contains(&body) {
                keep.push(body);
                match d.bodies.iter().find(|b| b.name == body) {
                    Some(b) if !b.parent.is_empty() => body = b.parent.as_str(),
                    Some(_) => break,
                    None => return Err(kino_robot::ModelError::UnknownFrame(body.into()).into()),
                }
            }
        }
        let legs = Description {
            name: format!("{} (legs)", d.name),
            source: d.source.clone(),
            bodies: d
                .bodies
                .iter()
                .filter(|b| keep.contains(&b.name.as_str()))
                .cloned()
                .collect(),
            sites: d
                .sites
                .iter()
                .filter(|s| SITES.contains(&s.name.as_str()))
                .cloned()
                .collect(),
        };
        let model = Model::from_description(&legs);
        let sdk = model
            .joints
            .iter()
            .map(|j| {
                kino_robot::joint_index(&j.name)
                    .ok_or_else(|| EstimatorError::Joint(j.name.clone()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let imu = site(&model, "imu_in_pelvis")?;
        let feet = [
            Frame::Site(site(&model, "left_foot")?),
            Frame::Site(site(&model, "right_foot")?),
        ];
        let s = &model.sites[imu];
        if model.bodies[s.body].parent.is_some() {
            return Err(EstimatorError::Config(
                "the IMU site must be on the root body".into(),
            ));
        }
        let (imu_pos, imu_rot) = (s.pos, DQuat::from_mat3(&s.rot).normalize());
        let kin = model.kinematics();
        let jac = vec![DVec3::ZERO; model.nv()];
        let jac_rot = vec![DVec3::ZERO; model.nv()];
        let qpos = model.qpos_zero();
        Ok(Estimator {
            cfg,
            model,
            kin,
            jac,
            jac_rot,
            qpos,
            sdk,
            feet,
            imu_pos,
            imu_rot,
            kf: Kf::new(),
            initialised: false,
            init_xy: [0.0; 2],
            last_time_s: f64::NEG_INFINITY,
            double_support: true,
            stance_s: [f64::INFINITY; 2],
            gated_run: 0,
            estimate: Estimate::default(),
            counters: Counters::default(),
        })
    }

    /// Starts over: the next accepted sample initialises the filter with the pelvis at `pelvis_xy`, the lower
    /// foot on the ground and the base at rest.
    pub fn reset(&mut self, pelvis_xy: [f64; 2]) {
        self.initialised = false;
        self.init_xy = pelvis_xy;
        self.last_time_s = f64::NEG_INFINITY;
        self.double_support = true;
        self.stance_s = [f64::INFINITY; 2];
        self.gated_run = 0;
        self.estimate = Estimate::default();
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The filter's covariance (IMU point position, velocity, feet; world frame).
    pub fn covariance(&self) -> &crate::filter::Mat12 {
        &self.kf.cov
    }

    fn check(&self, s: &Sample) -> Result<(), Rejection> {
        let finite = s.time_s.is_finite()
            && s.imu_quat
                .iter()
                .chain(&s.gyro)
                .chain(&s.accel)
                .chain(&s.q)
                .chain(&s.dq)
                .all(|v| v.is_finite());
        if !finite {
            return Err(Rejection::NonFinite);
        }
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let qn = norm(&s.imu_quat);
        let plausible = (0.9..=1.1).contains(&qn)
            && norm(&s.accel) <= self.cfg.max_accel
            && norm(&s.gyro) <= self.cfg.max_gyro
            && s.dq.iter().all(|v| v.abs() <= self.cfg.max_joint_rate);
        if !plausible {
            return Err(Rejection::Implausible);
        }
        if s.time_s <= self.last_time_s {
            return Err(Rejection::Stale);
        }
        Ok(())
    }

    /// Feeds one sample. A rejected sample changes nothing but the counters and the estimate's `valid`.
    pub fn update(&mut self, s: &Sample) -> Result<&Estimate, Rejection> {
        if let Err(r) = self.check(s) {
            match r {
                Rejection::NonFinite => self.counters.non_finite += 1,
                Rejection::Implausible => self.counters.implausible += 1,
                Rejection::Stale => self.counters.stale += 1,
            }
            self.estimate.valid = false;
            return Err(r);
        }
        let q_imu = quat_wxyz(s.imu_quat).normalize();
        let r_pelvis = q_imu * self.imu_rot.conjugate();
        let rot = DMat3::from_quat(r_pelvis);
        let omega = self.imu_rot * DVec3::from(s.gyro);
        let legs = self.leg_kinematics(rot, omega, &s.q, &s.dq);
        let contact = s.contact.unwrap_or_else(|| self.detect_contact(&legs));
        if !self.initialised {
            self.initialise(rot, &legs);
        } else {
            let mut dt = s.time_s - self.last_time_s;
            if dt > self.cfg.max_dt_s {
                dt = self.cfg.max_dt_s;
                self.counters.gaps += 1;
            }
            let g = Vec3::new(0.0, 0.0, -self.cfg.gravity);
            let a = nv(q_imu * DVec3::from(s.accel)) + g;
            let qn = ProcessNoise {
                pos: self.cfg.q_pos,
                vel: self.cfg.q_vel,
                foot_stance: self.cfg.q_foot_stance,
                foot_swing: self.cfg.q_foot_swing,
            };
            self.kf.predict(&a, dt, &qn, contact);
            for (t, &c) in self.stance_s.iter_mut().zip(&contact) {
                *t = if c { *t + dt } else { 0.0 };
            }
            self.correct(&legs, contact);
        }
        self.last_time_s = s.time_s;
        self.counters.accepted += 1;
        self.write_estimate(s.time_s, rot, r_pelvis, omega, contact);
        Ok(&self.estimate)
    }

    fn leg_kinematics(
        &mut self,
        rot: DMat3,
        omega: DVec3,
        q: &[f64; NUM_JOINTS],
        dq: &[f64; NUM_JOINTS],
    ) -> LegKinematics {
        // Pelvis at the origin with identity orientation: positions and Jacobian columns in the pelvis frame.
        for (j, &i) in self.sdk.iter().enumerate() {
            self.qpos[7 + j] = q[i];
        }
        self.model.forward(&self.qpos, &mut self.kin);
        let mut out = LegKinematics {
            rel: [DVec3::ZERO; 2],
            low_z: [0.0; 2],
            pivot_vel: [DVec3::ZERO; 2],
            pivot_dz: [0.0; 2],
        };
        for (i, &f) in self.feet.iter().enumerate() {
            let (p, r_foot) = self.model.frame_pose(&self.kin, f);
            self.model
                .jacobian(&self.kin, f, &mut self.jac, &mut self.jac_rot);
            let (mut v_joints, mut w_joints) = (DVec3::ZERO, DVec3::ZERO);
            for (j, &i) in self.sdk.iter().enumerate() {
                v_joints += self.jac[6 + j] * dq[i];
                w_joints += self.jac_rot[6 + j] * dq[i];
            }
            // Velocity of a point of the foot, pelvis frame, relative to the IMU point.
            let w_foot = omega + w_joints;
            let vel_of =
                |point: DVec3| omega.cross(p - self.imu_pos) + v_joints + w_foot.cross(point - p);
            let x = r_foot.col(0);
            let heel = p - x * self.cfg.sole_heel_m;
            let toe = p + x * self.cfg.sole_toe_m;
            let z = |point: DVec3| (rot * (point - self.imu_pos)).z;
            let (zh, zc, zt) = (z(heel), z(p), z(toe));
            let pivot = if (zh - zt).abs() <= self.cfg.flat_tol_m {
                p
            } else if zh < zt {
                heel
            } else {
                toe
            };
            out.rel[i] = rot * (p - self.imu_pos);
            out.low_z[i] = zh.min(zc).min(zt);
            out.pivot_vel[i] = rot * vel_of(pivot);
            out.pivot_dz[i] = z(pivot) - zc;
        }
        out
    }

    fn detect_contact(&mut self, legs: &LegKinematics) -> [bool; 2] {
        let c = &self.cfg.contact;
        let low = if legs.low_z[0] <= legs.low_z[1] { 0 } else { 1 };
        let height = legs.low_z[1 - low] - legs.low_z[low];
        let speed = (legs.pivot_vel[0] - legs.pivot_vel[1]).length();
        self.double_support = if self.double_support {
            height < c.height_off_m && speed < c.speed_off_mps
        } else {
            height < c.height_on_m && speed < c.speed_on_mps
        };
        let mut contact = [false; 2];
        contact[low] = true;
        contact[1 - low] = self.double_support;
        contact
    }

    fn initialise(&mut self, rot: DMat3, legs: &LegKinematics) {
        let low = legs.low_z[0].min(legs.low_z[1]);
        let imu_offset = rot * self.imu_pos;
        let p = Vec3::new(
            self.init_xy[0] + imu_offset.x,
            self.init_xy[1] + imu_offset.y,
            self.cfg.ground_height_m - low,
        );
        self.kf.x.fill(0.0);
        self.kf.x.fixed_rows_mut::<3>(P).copy_from(&p);
        for (i, r) in legs.rel.iter().enumerate() {
            self.kf
                .x
                .fixed_rows_mut::<3>(FOOT[i])
                .copy_from(&(p + nv(*r)));
        }
        self.kf.cov.fill(0.0);
        for k in 0..3 {
            // The origin is defined here (tiny xy variance); height from kinematics; the base may be moving.
            self.kf.cov[(P + k, P + k)] = if k == 2 { 1e-4 } else { 1e-6 };
            self.kf.cov[(V + k, V + k)] = 0.25;
            for f in FOOT {
                self.kf.cov[(f + k, f + k)] = if k == 2 { 1e-4 } else { 1e-6 };
            }
        }
        self.initialised = true;
    }

    fn correct(&mut self, legs: &LegKinematics, contact: [bool; 2]) {
        let cfg = self.cfg;
        // Foot position relative to the base, every foot: p − f = −rel.
        for (i, r) in legs.rel.iter().enumerate() {
            for k in 0..3 {
                self.kf
                    .update_scalar(&[(P + k, 1.0), (FOOT[i] + k, -1.0)], -r[k], cfg.r_foot_pos);
            }
        }
        // Base velocity from each foot in contact, gated by its normalised innovation.
        let mut take = [false; 2];
        for i in 0..2 {
            if contact[i] {
                take[i] = self.velocity_innovation(&legs.pivot_vel[i]) <= cfg.velocity_gate;
                if !take[i] {
                    self.counters.gated += 1;
                }
            }
        }
        let any_contact = contact[0] || contact[1];
        if any_contact && !take[0] && !take[1] {
            self.gated_run += 1;
            if self.gated_run > cfg.max_gated_updates {
                take = contact;
            }
        } else {
            self.gated_run = 0;
        }
        for i in 0..2 {
            if !take[i] {
                continue;
            }
            let trust = (self.stance_s[i] / cfg.touchdown_ramp_s).min(1.0);
            let scale = 1.0 + (1.0 - trust) * cfg.suspect;
            for k in 0..3 {
                self.kf.update_scalar(
                    &[(V + k, 1.0)],
                    -legs.pivot_vel[i][k],
                    cfg.r_foot_vel * scale,
                );
            }
            // The pivot is on the ground, so the sole site (the foot state) is at ground − pivot_dz.
            self.kf.update_scalar(
                &[(FOOT[i] + 2, 1.0)],
                cfg.ground_height_m - legs.pivot_dz[i],
                cfg.r_foot_height * scale,
            );
        }
        self.kf.symmetrize();
    }

    /// eᵀ S⁻¹ e of a foot's velocity measurement (3-D, S = P_vv + R).
    fn velocity_innovation(&self, foot_vel: &DVec3) -> f64 {
        let e = -nv(*foot_vel) - self.kf.vel();
        let s = self.kf.cov.fixed_view::<3, 3>(V, V).into_owned()
            + nalgebra::Matrix3::identity() * self.cfg.r_foot_vel;
        match s.cholesky() {
            Some(ch) => e.dot(&ch.solve(&e)),
            None => f64::INFINITY,
        }
    }

    fn write_estimate(
        &mut self,
        time_s: f64,
        rot: DMat3,
        r_pelvis: DQuat,
        omega: DVec3,
        contact: [bool; 2],
    ) {
        let p = gv(&self.kf.pos());
        let v = gv(&self.kf.vel());
        let root = p - rot * self.imu_pos;
        let v_world = v - rot * omega.cross(self.imu_pos);
        let v_body = rot.transpose() * v_world;
        let pvv = self.kf.cov.fixed_view::<3, 3>(V, V).into_owned();
        let rn = nalgebra::Matrix3::from_fn(|i, j| rot.col(j)[i]);
        let body_cov = rn.transpose() * pvv * rn;
        let e = &mut self.estimate;
        e.valid = true;
        e.time_s = time_s;
        e.root_pos = root.to_array();
        e.root_quat = [r_pelvis.w, r_pelvis.x, r_pelvis.y, r_pelvis.z];
        e.base_lin_vel = v_body.to_array();
        e.base_lin_vel_world = v_world.to_array();
        for k in 0..3 {
            e.pos_var[k] = self.kf.cov[(P + k, P + k)];
            e.vel_var[k] = body_cov[(k, k)];
        }
        e.foot_contact = contact;
        for i in 0..2 {
            e.foot_pos[i] = gv(&self.kf.foot(i)).to_array();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_configuration_with_a_non_positive_noise_or_a_negative_sole_is_refused() {
        let bad = [
            EstimatorConfig {
                r_foot_vel: 0.0,
                ..EstimatorConfig::default()
            },
            EstimatorConfig {
                q_vel: f64::NAN,
                ..EstimatorConfig::default()
            },
            EstimatorConfig {
                sole_toe_m: -0.1,
                ..EstimatorConfig::default()
            },
            EstimatorConfig {
                velocity_gate: 0.0,
                ..EstimatorConfig::default()
            },
        ];
        for cfg in bad {
            assert!(matches!(Estimator::g1(cfg), Err(EstimatorError::Config(_))));
        }
        assert!(Estimator::g1(EstimatorConfig::default()).is_ok());
    }

    #[test]
    fn a_rolling_foot_stands_on_its_lower_end_and_a_flat_one_on_its_sole() {
        let mut est = Estimator::g1(EstimatorConfig::default()).unwrap();
        let (rot, omega) = (DMat3::IDENTITY, DVec3::ZERO);
        let mut q = kino_robot::default_pose();
        let dq = [0.0; NUM_JOINTS];
        let flat = est.leg_kinematics(rot, omega, &q, &dq);
        // The default pose stands on (nearly: 0.6 mm heel to toe) flat feet: the pivot is level with the sole site.
        for i in 0..2 {
            assert!(flat.pivot_dz[i].abs() < 1e-3, "{:?}", flat.pivot_dz);
            assert!((flat.low_z[i] - flat.rel[i].z).abs() < 1e-3);
        }
        // Toes down on the left (ankle pitch +0.3 rad turns the sole's front down): it stands on its toe, below
        // the sole site; the toe's velocity, not the sole site's, is the one that vanishes while it rolls.
        q[4] += 0.3;
        let mut dq = dq;
        dq[4] = 1.0;
        let rolled = est.leg_kinematics(rot, omega, &q, &dq);
        let toe_drop = est.cfg.sole_toe_m * 0.3f64.sin();
        assert!(
            (rolled.pivot_dz[0] + toe_drop).abs() < 0.01,
            "toe {:.4} below the sole site, expected ≈ {toe_drop:.4}",
            -rolled.pivot_dz[0]
        );
        assert!(rolled.low_z[0] < rolled.rel[0].z);
        assert!(rolled.pivot_dz[1].abs() < 1e-3, "the right foot is flat");
        // About the ankle, the toe moves ≈ (toe distance) × rate; the sole site, 3.7 cm below the ankle, less.
        assert!(rolled.pivot_vel[0].length() > 0.05);
    }
}
