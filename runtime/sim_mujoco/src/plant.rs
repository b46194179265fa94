//! The MuJoCo plant: a G1 in a scene, stepped at the physics rate with the PD law of the G1's motor drivers.
//!
//! Independent of the bus: the sim process (runtime/sim) subscribes to joint commands and publishes the state
//! around it; tests and benchmarks drive it directly.
use crate::config::{Armature, RobotConfig};
use crate::scene::SceneSpec;
use crate::SimError;
use ipc_schemas::{
    object_contact, state_flags, Header, JointCommand, ObjectState, RobotState, NUM_JOINTS,
};
use kino_robot::JOINTS;
use mujoco_rs::mujoco_c;
use mujoco_rs::prelude::{MjData, MjModel, MjtDisableBit, MjtJoint, MjtObjBase, MjtSensor};
use std::sync::Arc;

/// Options of the physics, independent of the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantOptions {
    /// Physics step, s (`None`: the model's `<option timestep>`; MuJoCo's default is 0.002 = 500 Hz).
    pub timestep: Option<f64>,
    /// Turn off shadows, multisampling and reflections for the offscreen camera: ≈ 8× cheaper frames on the
    /// software rasteriser with a still clear image (shared/notes/mujoco_rendering.md §7). Physics unaffected.
    pub cheap_rendering: bool,
}

impl Default for PlantOptions {
    fn default() -> Self {
        PlantOptions {
            timestep: None,
            cheap_rendering: true,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    qpos: usize,
    dof: usize,
}

#[derive(Debug, Clone, Copy)]
struct ObjectSlot {
    qpos: usize,
    body: usize,
    half_extents: [f64; 3],
}

/// The window of [`MujocoPlant::object_held`], physics steps (50 ms at 2 ms).
pub const HELD_WINDOW_STEPS: u32 = 25;

/// Bodies of the arms from the elbow out (the forearm, wrists and hand), left and right: the parts that hold an
/// object.
const ELBOWS: [&str; 2] = ["left_elbow_link", "right_elbow_link"];

/// Where things start (see [`MujocoPlant::place`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub robot_pos: [f64; 3],
    pub robot_yaw: f64,
    /// Joint angles in SDK order; `None` keeps the model's.
    pub robot_joints: Option<[f64; NUM_JOINTS]>,
    /// Object centre and yaw; `None` keeps the scene's.
    pub object: Option<([f64; 3], f64)>,
}

/// Contacts seen in the last physics step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Contacts {
    /// Left, right foot touching anything.
    pub feet: [bool; 2],
    /// Contacts between a robot body other than the feet and a non-robot body (a fall, a knee on the floor).
    pub other_robot: u32,
    /// All contacts.
    pub total: u32,
}

/// A G1 in a MuJoCo scene.
pub struct MujocoPlant {
    data: MjData<Arc<MjModel>>,
    model: Arc<MjModel>,
    cfg: RobotConfig,
    joints: [Option<Slot>; NUM_JOINTS],
    root: Slot,
    root_body: usize,
    /// Orientation of the IMU site in the root body frame (w x y z); identity without a site.
    imu_in_root: [f64; 4],
    has_imu_site: bool,
    torso_site: Option<usize>,
    accel_adr: Option<usize>,
    feet: [Option<usize>; 2],
    object: Option<ObjectSlot>,
    /// Per body: 0 / 1 when it is part of the left / right arm from the elbow out, else -1.
    arm_side: Vec<i8>,
    /// Physics steps since the object last touched the left hand, the right hand and the environment
    /// ([`object_contact`] bit order).
    since_contact: [u32; 3],
    cmd: JointCommand,
    has_command: bool,
    rejected_commands: u64,
    tau: [f64; NUM_JOINTS],
    tick: u64,
    seq: u64,
}

impl MujocoPlant {
    /// Load a scene and configure the robot in it.
    pub fn load(scene: &SceneSpec, cfg: RobotConfig, opts: PlantOptions) -> Result<Self, SimError> {
        Self::from_model(scene.load()?, cfg, opts)
    }

    /// Configure a compiled model (armature, timestep, actuation) and wrap it.
    pub fn from_model(
        mut model: MjModel,
        cfg: RobotConfig,
        opts: PlantOptions,
    ) -> Result<Self, SimError> {
        if let Some(dt) = opts.timestep {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(SimError::Timestep(dt));
            }
            model.opt_mut().timestep = dt;
        }
        // The backend applies the motor drivers' PD itself (generalised forces on the joints); the model's own
        // actuators (torque motors in the 12-DoF model, position servos in g1_mjlab_nomesh.xml) must not add to it.
        model.opt_mut().disableflags |= MjtDisableBit::mjDSBL_ACTUATION as i32;
        if opts.cheap_rendering {
            let vis = model.vis_mut();
            vis.quality.shadowsize = 0;
            vis.quality.offsamples = 0;
            // Floor reflections cost a second render pass.
            for r in model.mat_reflectance_mut().iter_mut() {
                *r = 0.0;
            }
            // The G1 MJCF without meshes is drawn by its collision geoms (group 3, 30 % opaque, which the camera
            // shows): opaque, so the robot reads clearly in a frame. Colour does not enter the physics.
            let groups = model.geom_group().to_vec();
            for (rgba, g) in model.geom_rgba_mut().iter_mut().zip(groups) {
                if g == 3 {
                    rgba[3] = 1.0;
                }
            }
        }

        // A scene attaches the robot with a name prefix (MuJoCo warns, into MUJOCO_LOG.TXT in the working
        // directory, about an empty one); the robot's names are looked up behind the prefix of its root body.
        let prefix = robot_prefix(&model, &cfg.root_body)
            .ok_or_else(|| SimError::NoRoot(cfg.root_body.clone()))?;
        let id =
            |m: &MjModel, t: MjtObjBase, name: &str| m.name_to_id(t, &format!("{prefix}{name}"));
        let mut joints = [None; NUM_JOINTS];
        for (i, j) in JOINTS.iter().enumerate() {
            if let Some(jid) = id(&model, MjtObjBase::mjOBJ_JOINT, j.name) {
                if model.jnt_type()[jid] != MjtJoint::mjJNT_HINGE {
                    return Err(SimError::Config(format!(
                        "joint `{}` is not a hinge",
                        j.name
                    )));
                }
                joints[i] = Some(Slot {
                    qpos: model.jnt_qposadr()[jid] as usize,
                    dof: model.jnt_dofadr()[jid] as usize,
                });
            }
        }
        if joints.iter().all(Option::is_none) {
            return Err(SimError::NoJoints);
        }
        if cfg.armature == Armature::JointTable {
            let arm = model.dof_armature_mut();
            for (i, s) in joints.iter().enumerate() {
                if let Some(s) = s {
                    arm[s.dof] = JOINTS[i].armature;
                }
            }
            set_const(&mut model);
        }

        let root_body = id(&model, MjtObjBase::mjOBJ_BODY, &cfg.root_body)
            .ok_or_else(|| SimError::NoRoot(cfg.root_body.clone()))?;
        let jadr = model.body_jntadr()[root_body];
        if jadr < 0 || model.jnt_type()[jadr as usize] != MjtJoint::mjJNT_FREE {
            return Err(SimError::NoRoot(cfg.root_body.clone()));
        }
        let root = Slot {
            qpos: model.jnt_qposadr()[jadr as usize] as usize,
            dof: model.jnt_dofadr()[jadr as usize] as usize,
        };

        // The IMU is rigidly on the root body in the G1 models: its orientation and gyro follow from the root's
        // qpos/qvel and the site's fixed offset, consistent with the state just integrated (site_xmat and cvel
        // after mj_step still describe the state before the step).
        let mut imu_in_root = [1.0, 0.0, 0.0, 0.0];
        let mut has_imu_site = false;
        let mut accel_adr = None;
        if let Some(sid) = id(&model, MjtObjBase::mjOBJ_SITE, &cfg.imu_site) {
            if model.site_bodyid()[sid] as usize == root_body {
                imu_in_root = model.site_quat()[sid];
                has_imu_site = true;
            }
            for s in 0..model.ffi().nsensor as usize {
                if model.sensor_type()[s] == MjtSensor::mjSENS_ACCELEROMETER
                    && model.sensor_objid()[s] as usize == sid
                {
                    accel_adr = Some(model.sensor_adr()[s] as usize);
                }
            }
        }
        let torso_site = id(&model, MjtObjBase::mjOBJ_SITE, &cfg.torso_imu_site);
        let feet = [
            id(&model, MjtObjBase::mjOBJ_BODY, &cfg.foot_bodies[0]),
            id(&model, MjtObjBase::mjOBJ_BODY, &cfg.foot_bodies[1]),
        ];

        let mut object = None;
        // The object belongs to the scene, not the robot: no prefix.
        if let Some(bid) = model.name_to_id(MjtObjBase::mjOBJ_BODY, &cfg.object_body) {
            let ja = model.body_jntadr()[bid];
            if ja >= 0 && model.jnt_type()[ja as usize] == MjtJoint::mjJNT_FREE {
                let gadr = model.body_geomadr()[bid];
                let half_extents = if gadr >= 0 {
                    model.geom_size()[gadr as usize]
                } else {
                    [0.0; 3]
                };
                object = Some(ObjectSlot {
                    qpos: model.jnt_qposadr()[ja as usize] as usize,
                    body: bid,
                    half_extents,
                });
            }
        }

        let elbows = ELBOWS.map(|n| id(&model, MjtObjBase::mjOBJ_BODY, n));
        let parent = model.body_parentid();
        let arm_side = (0..model.ffi().nbody as usize)
            .map(|b| {
                let mut x = b;
                while x != 0 {
                    if let Some(s) = elbows.iter().position(|e| *e == Some(x)) {
                        return s as i8;
                    }
                    x = parent[x] as usize;
                }
                -1
            })
            .collect();

        let model = Arc::new(model);
        let data = MjData::try_new(model.clone()).map_err(|e| SimError::Load {
            path: "<model>".into(),
            message: e.to_string(),
        })?;
        let mut plant = MujocoPlant {
            data,
            model,
            cfg,
            joints,
            root,
            root_body,
            imu_in_root,
            has_imu_site,
            torso_site,
            accel_adr,
            feet,
            object,
            arm_side,
            since_contact: [u32::MAX; 3],
            cmd: JointCommand::default(),
            has_command: false,
            rejected_commands: 0,
            tau: [0.0; NUM_JOINTS],
            tick: 0,
            seq: 0,
        };
        plant.reset();
        Ok(plant)
    }

    /// Shows a recorded configuration (robot root and joints, the object's pose): writes qpos and runs the
    /// kinematics, for rendering a replay ([`crate::replay::Replay`], which owns its plant and never steps it).
    /// Never used on a plant that simulates: its object moves by the integrator alone.
    pub(crate) fn show(&mut self, state: &RobotState, object: Option<&ObjectState>) {
        let q = self.data.qpos_mut();
        let r = self.root.qpos;
        for k in 0..3 {
            q[r + k] = f64::from(state.root_pos[k]);
        }
        for k in 0..4 {
            q[r + 3 + k] = f64::from(state.root_quat[k]);
        }
        for (i, s) in self.joints.iter().enumerate() {
            if let Some(s) = s {
                q[s.qpos] = f64::from(state.q[i]);
            }
        }
        if let (Some(slot), Some(o)) = (self.object, object.filter(|o| o.valid != 0)) {
            for k in 0..3 {
                q[slot.qpos + k] = f64::from(o.pos[k]);
            }
            for k in 0..4 {
                q[slot.qpos + 3 + k] = f64::from(o.quat[k]);
            }
        }
        self.data.forward();
    }

    /// Back to the model's initial state (qpos0, zero velocity), with no command received.
    pub fn reset(&mut self) {
        self.data.reset();
        // Positions of bodies, sites and contacts for the first state/render before any step.
        self.data.forward();
        self.has_command = false;
        self.cmd = JointCommand::default();
        self.tau = [0.0; NUM_JOINTS];
        self.tick = 0;
        self.since_contact = [u32::MAX; 3];
    }

    /// The configuration the plant was built with.
    pub fn config(&self) -> &RobotConfig {
        &self.cfg
    }

    /// The compiled model.
    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    /// The simulation data (read-only; drive the plant through [`apply_command`](Self::apply_command)).
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    /// Mutable data for renderers and tests that place the robot; the next step uses whatever is written.
    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }

    /// Physics step, s.
    pub fn timestep(&self) -> f64 {
        self.model.opt().timestep
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Physics steps since the last reset.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// True when SDK joint `i` exists in the model (the 12-DoF model has only the legs, 0–11).
    pub fn has_joint(&self, i: usize) -> bool {
        self.joints.get(i).is_some_and(Option::is_some)
    }

    /// Number of G1 joints present in the model.
    pub fn num_joints_present(&self) -> usize {
        self.joints.iter().filter(|s| s.is_some()).count()
    }

    /// Commands refused because a field was not finite (the previous command stays in force).
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }

    /// The hold command of the configuration: every joint PD-held at its hold target with its hold gains.
    pub fn hold_command(&self) -> JointCommand {
        let mut c = JointCommand::default();
        for (i, h) in self.cfg.hold.iter().enumerate() {
            c.q[i] = h.q as f32;
            c.kp[i] = h.kp as f32;
            c.kd[i] = h.kd as f32;
        }
        c
    }

    /// Latch a joint command; it is applied at every physics step until the next one. A command with a
    /// non-finite field is refused (the motor drivers would otherwise produce NaN torques).
    pub fn apply_command(&mut self, cmd: &JointCommand) -> bool {
        if !cmd.is_finite() {
            self.rejected_commands += 1;
            return false;
        }
        self.cmd = *cmd;
        self.has_command = true;
        true
    }

    /// One physics step: the PD law of the latched command (or of the hold configuration before the first
    /// command), clamped to the effort limits as the G1's motor drivers do, then `mj_step`.
    pub fn step(&mut self) {
        let hold;
        let cmd = if self.has_command {
            &self.cmd
        } else {
            hold = self.hold_command();
            &hold
        };
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        let mut tau = [0.0f64; NUM_JOINTS];
        for (i, s) in self.joints.iter().enumerate() {
            if let Some(s) = s {
                let t = f64::from(cmd.kp[i]) * (f64::from(cmd.q[i]) - qpos[s.qpos])
                    + f64::from(cmd.kd[i]) * (f64::from(cmd.dq[i]) - qvel[s.dof])
                    + f64::from(cmd.tau_ff[i]);
                let lim = self.cfg.effort_limit[i];
                tau[i] = t.clamp(-lim, lim);
            }
        }
        let frc = self.data.qfrc_applied_mut();
        for (i, s) in self.joints.iter().enumerate() {
            if let Some(s) = s {
                frc[s.dof] = tau[i];
            }
        }
        self.tau = tau;
        self.data.step();
        self.tick += 1;
        let bits = self.object_contacts();
        for (k, since) in self.since_contact.iter_mut().enumerate() {
            *since = if bits & (1 << k) != 0 {
                0
            } else {
                since.saturating_add(1)
            };
        }
    }

    /// Places the layout before physics starts: the robot's root (position, yaw), optionally its joints, and the
    /// object (centre, yaw; it stays upright). Refused once physics has stepped — after start-up nothing writes the
    /// object's state but MuJoCo's integrator.
    pub fn place(&mut self, layout: &Layout) -> Result<(), SimError> {
        if self.tick > 0 {
            return Err(SimError::Config(
                "the layout can be placed only before the first physics step".into(),
            ));
        }
        let (root, joints) = (self.root, self.joints);
        let object = self.object;
        let q = self.data.qpos_mut();
        let (s, c) = (0.5 * layout.robot_yaw).sin_cos();
        q[root.qpos..root.qpos + 3].copy_from_slice(&layout.robot_pos);
        q[root.qpos + 3..root.qpos + 7].copy_from_slice(&[c, 0.0, 0.0, s]);
        if let Some(jq) = layout.robot_joints {
            for (i, slot) in joints.iter().enumerate() {
                if let Some(slot) = slot {
                    q[slot.qpos] = jq[i];
                }
            }
        }
        if let (Some((pos, yaw)), Some(o)) = (layout.object, object) {
            let (s, c) = (0.5 * yaw).sin_cos();
            q[o.qpos..o.qpos + 3].copy_from_slice(&pos);
            q[o.qpos + 3..o.qpos + 7].copy_from_slice(&[c, 0.0, 0.0, s]);
        }
        self.data.qvel_mut().fill(0.0);
        self.data.forward();
        Ok(())
    }

    /// Whether the compiled model has equality constraints (welds, connects): the task's object must be held
    /// by contact forces alone, so the project's scenes have none.
    pub fn equality_constraints(&self) -> usize {
        self.model.ffi().neq as usize
    }

    /// Torques applied in the last step, SDK order (0 for absent joints).
    pub fn applied_torque(&self) -> &[f64; NUM_JOINTS] {
        &self.tau
    }

    /// Ground-truth root pose: position (m) and orientation (w x y z) in the world frame.
    pub fn root_pose(&self) -> ([f64; 3], [f64; 4]) {
        let q = self.data.qpos();
        let a = self.root.qpos;
        (
            [q[a], q[a + 1], q[a + 2]],
            [q[a + 3], q[a + 4], q[a + 5], q[a + 6]],
        )
    }

    /// Joint positions and velocities in SDK order (0 for absent joints), f64.
    pub fn joint_state(&self) -> ([f64; NUM_JOINTS], [f64; NUM_JOINTS]) {
        let (qpos, qvel) = (self.data.qpos(), self.data.qvel());
        let mut q = [0.0; NUM_JOINTS];
        let mut dq = [0.0; NUM_JOINTS];
        for (i, s) in self.joints.iter().enumerate() {
            if let Some(s) = s {
                q[i] = qpos[s.qpos];
                dq[i] = qvel[s.dof];
            }
        }
        (q, dq)
    }

    /// The floating-base configuration in the project's layout — root position, root quaternion (w x y z), 29
    /// joint angles in SDK order — and the joint rates: what a whole-body controller reads (ground truth).
    pub fn configuration(&self) -> ([f64; 7 + NUM_JOINTS], [f64; NUM_JOINTS]) {
        let (rp, rq) = self.root_pose();
        let (q, dq) = self.joint_state();
        let mut qpos = [0.0; 7 + NUM_JOINTS];
        qpos[..3].copy_from_slice(&rp);
        qpos[3..7].copy_from_slice(&rq);
        qpos[7..].copy_from_slice(&q);
        (qpos, dq)
    }

    /// Pelvis IMU: orientation (w x y z, world) and gyro (rad/s, IMU frame), from the current qpos/qvel.
    pub fn imu(&self) -> ([f64; 4], [f64; 3]) {
        let (_, root_q) = self.root_pose();
        let v = self.data.qvel();
        let d = self.root.dof;
        // Free-joint angular velocity is expressed in the root body frame.
        let w_root = [v[d + 3], v[d + 4], v[d + 5]];
        if !self.has_imu_site {
            return (root_q, w_root);
        }
        let q = quat_mul(&root_q, &self.imu_in_root);
        (q, quat_rotate_inv(&self.imu_in_root, &w_root))
    }

    /// Contacts of the last step.
    pub fn contacts(&self) -> Contacts {
        let m = &self.model;
        let bodyid = m.geom_bodyid();
        let rootid = m.body_rootid();
        let robot_root = rootid[self.root_body];
        let mut c = Contacts::default();
        for con in self.data.contact() {
            c.total += 1;
            let b = [
                bodyid[con.geom[0] as usize] as usize,
                bodyid[con.geom[1] as usize] as usize,
            ];
            let robot = [rootid[b[0]] == robot_root, rootid[b[1]] == robot_root];
            for body in b {
                for (f, foot) in self.feet.iter().enumerate() {
                    if Some(body) == *foot {
                        c.feet[f] = true;
                    }
                }
            }
            let is_foot = |x: usize| self.feet.contains(&Some(x));
            if robot[0] != robot[1]
                && ((robot[0] && !is_foot(b[0])) || (robot[1] && !is_foot(b[1])))
            {
                c.other_robot += 1;
            }
        }
        c
    }

    /// Write the robot state as the G1 would report it, plus ground truth (flagged).
    pub fn write_state(&mut self, s: &mut RobotState) {
        self.seq += 1;
        let (pos, quat) = self.root_pose();
        let (imu_q, gyro) = self.imu();
        let (q, dq) = self.joint_state();
        let v = self.data.qvel();
        let d = self.root.dof;
        // Free-joint linear velocity is in the world frame; the message carries it in the body frame.
        let v_body = quat_rotate_inv(&quat, &[v[d], v[d + 1], v[d + 2]]);
        let g = quat_rotate_inv(&imu_q, &[0.0, 0.0, -1.0]);
        s.header = Header::now(self.seq, ipc_schemas::source::SIM_MUJOCO);
        s.tick = self.tick;
        s.applied_command_seq = if self.has_command {
            self.cmd.header.seq
        } else {
            0
        };
        s.base_lin_vel = f32x(&v_body);
        s.base_ang_vel = f32x(&gyro);
        s.imu_quat = f32x(&imu_q);
        s.projected_gravity = f32x(&g);
        s.accel = match self.accel_adr {
            Some(a) => {
                let sd = self.data.sensordata();
                f32x(&[sd[a], sd[a + 1], sd[a + 2]])
            }
            None => [0.0; 3],
        };
        s.q = f32x(&q);
        s.dq = f32x(&dq);
        s.tau = f32x(&self.tau);
        s.root_pos = f32x(&pos);
        s.root_quat = f32x(&quat);
        s.flags = state_flags::GROUND_TRUTH;
        if let Some(site) = self.torso_site {
            let mut tq = [0.0; 4];
            let mat = self.data.site_xmat()[site];
            // SAFETY: both pointers reference live arrays of the sizes the function signature states.
            unsafe { mujoco_c::mju_mat2Quat(&mut tq, &mat) };
            let mut vel = [0.0; 6];
            // SAFETY: valid model/data pointers; `site` is a site id found by name in this model.
            unsafe {
                mujoco_c::mj_objectVelocity(
                    self.model.ffi(),
                    self.data.ffi(),
                    MjtObjBase::mjOBJ_SITE as i32,
                    site as i32,
                    &mut vel,
                    1,
                )
            };
            s.torso_imu_quat = f32x(&tq);
            s.torso_gyro = f32x(&[vel[0], vel[1], vel[2]]);
            s.flags |= state_flags::HAS_TORSO_IMU;
        }
        let c = self.contacts();
        s.foot_contact = [c.feet[0] as u8, c.feet[1] as u8];
    }

    /// The robot state (see [`write_state`](Self::write_state)).
    pub fn state(&mut self) -> RobotState {
        let mut s = RobotState::default();
        self.write_state(&mut s);
        s
    }

    /// Pose of the scene's object (ground truth), when the scene has one.
    pub fn object_state(&self) -> Option<ObjectState> {
        let o = self.object?;
        let q = self.data.qpos();
        let a = o.qpos;
        Some(ObjectState {
            header: Header::now(self.seq, ipc_schemas::source::SIM_MUJOCO),
            pos: f32x(&[q[a], q[a + 1], q[a + 2]]),
            quat: f32x(&[q[a + 3], q[a + 4], q[a + 5], q[a + 6]]),
            half_extents: f32x(&o.half_extents),
            object_id: 1,
            valid: 1,
            attached: self.object_held() as u8,
            contacts: self.object_contacts(),
            source: ipc_schemas::object_source::SIMULATOR,
            age_ms: 0,
        })
    }

    /// Held: the arms touched the object within the last [`HELD_WINDOW_STEPS`] steps and nothing but the robot
    /// did — it is off the floor, carried by the robot (a squeezed box chatters in and out of contact with a palm
    /// from step to step, and rests on a forearm as often as on a palm).
    pub fn object_held(&self) -> bool {
        let [l, r, env] = self.since_contact;
        (l < HELD_WINDOW_STEPS || r < HELD_WINDOW_STEPS) && env >= HELD_WINDOW_STEPS
    }

    /// What touched the object in the last physics step ([`object_contact`] bits): MuJoCo's contacts, never a
    /// command or a goal. Held = both hands and nothing else.
    pub fn object_contacts(&self) -> u8 {
        let Some(o) = self.object else {
            return 0;
        };
        let m = &self.model;
        let bodyid = m.geom_bodyid();
        let rootid = m.body_rootid();
        let robot_root = rootid[self.root_body];
        let mut bits = 0u8;
        for con in self.data.contact() {
            let b = [
                bodyid[con.geom[0] as usize] as usize,
                bodyid[con.geom[1] as usize] as usize,
            ];
            let peer = if b[0] == o.body {
                b[1]
            } else if b[1] == o.body {
                b[0]
            } else {
                continue;
            };
            bits |= match self.arm_side[peer] {
                0 => object_contact::LEFT_HAND,
                1 => object_contact::RIGHT_HAND,
                _ if rootid[peer] == robot_root => 0,
                _ => object_contact::ENVIRONMENT,
            };
        }
        bits
    }
}

/// The name prefix of the robot: `P` when a body is named `P` + `root` (exact name first).
fn robot_prefix(model: &MjModel, root: &str) -> Option<String> {
    if model.name_to_id(MjtObjBase::mjOBJ_BODY, root).is_some() {
        return Some(String::new());
    }
    (0..model.ffi().nbody as usize).find_map(|b| {
        let n = model.id_to_name(MjtObjBase::mjOBJ_BODY, b)?;
        n.strip_suffix(root).map(str::to_string)
    })
}

/// Recompute the model constants that depend on inertia (MuJoCo's compiler does this; changing armature after
/// compilation must redo it so contact regularisation sees the new inertia, as with armature in the XML).
fn set_const(model: &mut MjModel) {
    // SAFETY: mj_makeData/mj_deleteData pair on a valid model; mj_setConst writes only model constants and the
    // scratch data. No Rust reference to the model's arrays is alive during the call.
    unsafe {
        let d = mujoco_c::mj_makeData(model.ffi());
        if !d.is_null() {
            mujoco_c::mj_setConst(model.ffi_mut(), d);
            mujoco_c::mj_deleteData(d);
        }
    }
}

fn f32x<const N: usize>(a: &[f64; N]) -> [f32; N] {
    a.map(|v| v as f32)
}

// The quaternion helpers live with the vocabulary; re-exported here where the plant's users look for them.
pub use ipc_schemas::geom::{quat_mul, quat_rotate_inv, quat_tilt, quat_yaw};
