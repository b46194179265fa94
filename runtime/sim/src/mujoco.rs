//! The MuJoCo backend of the `sim` process: kino_sim_mujoco's physics plant behind [`Backend`], driven by the
//! `control` process over the bus exactly as the robot would be.
//!
//! Each physics step applies the PD law of the latest joint command, clamped to the effort limits (the plant does
//! that, as the G1's motor drivers do). Like the real robot's bridge, the backend damps on its own authority
//! (kp 0, kd from configuration) when commands stop arriving for `command_stale_ms` of simulated time, when a
//! command fails the joint-limit check, or while the supervisor's override says so. Physics starts with the first
//! command: until a controller is connected the backend publishes the initial state without stepping (a robot
//! standing free with no controller would fall — the gantry of a real bring-up).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ipc_schemas::{state_flags, CameraFrame, JointCommand, ObjectState, RobotState, NUM_JOINTS};
use kino_estimator::{
    EncoderNoise, Estimator, EstimatorConfig, ImuNoise, Sample, SimulatedSensors,
};
use kino_sim_mujoco::{Camera, CameraConfig, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};

use crate::process::Backend;
use kino_robot::guard::{CommandCheck, CommandGuard};

/// The backend's own damping.
#[derive(Debug, Clone, Copy)]
pub struct MujocoBackendConfig {
    /// Commands older than this (simulated time) make the backend damp, ms.
    pub command_stale_ms: f64,
    /// Damping gain of the backend's own damping, N·m·s/rad.
    pub damping_kd: f32,
}

impl Default for MujocoBackendConfig {
    fn default() -> Self {
        Self {
            command_stale_ms: 50.0,
            damping_kd: 2.0,
        }
    }
}

/// The cameras (the third-person view for the VLM, optionally the head camera) published on the camera topic at a
/// low rate, each frame tagged with its camera. They render in their own thread
/// from its own copy of the scene (software rendering takes milliseconds, which would stall physics): the physics
/// loop only copies `qpos` into a shared buffer when the lock is free (never waits for it).
pub struct CameraFeed {
    qpos: Arc<Mutex<Vec<f64>>>,
    updates: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<u64, String>>>,
    every_steps: u64,
}

impl CameraFeed {
    /// Starts the render thread: `hz` frames per second of simulated time, published on `root`'s camera topic.
    pub fn start(
        root: &str,
        scene: SceneSpec,
        robot: RobotConfig,
        cams: Vec<CameraConfig>,
        hz: f64,
        dt: f64,
    ) -> Result<Self, String> {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(format!("camera rate {hz} Hz must be positive"));
        }
        let qpos = Arc::new(Mutex::new(Vec::new()));
        // 1: the initial state is rendered and published at once (physics waits for the first command).
        let updates = Arc::new(AtomicU64::new(1));
        let stop = Arc::new(AtomicBool::new(false));
        let (q2, u2, s2, root) = (
            qpos.clone(),
            updates.clone(),
            stop.clone(),
            root.to_string(),
        );
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        let thread = std::thread::Builder::new()
            .name("sim-camera".into())
            .stack_size(8 << 20)
            .spawn(move || -> Result<u64, String> {
                let setup = || -> Result<_, String> {
                    let mut plant = MujocoPlant::load(&scene, robot, PlantOptions::default())
                        .map_err(|e| e.to_string())?;
                    let cams = cams
                        .iter()
                        .map(|c| Camera::new(&plant, *c))
                        .collect::<Result<Vec<_>, _>>()
                        .map_err(|e| e.to_string())?;
                    let bus =
                        kino_bus::Bus::new(&root, "sim-camera", ipc_schemas::source::SIM_MUJOCO)
                            .map_err(|e| e.to_string())?;
                    let publ = bus.publisher::<CameraFrame>().map_err(|e| e.to_string())?;
                    *q2.lock().unwrap_or_else(|p| p.into_inner()) = plant.data().qpos().to_vec();
                    plant.data_mut().forward();
                    Ok((plant, cams, bus, publ))
                };
                let (mut plant, mut cams, _bus, mut publ) = match setup() {
                    Ok(v) => {
                        let _ = ready_tx.send(Ok(()));
                        v
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.clone()));
                        return Err(e);
                    }
                };
                let mut frame = Box::<CameraFrame>::default();
                let (mut seen, mut published) = (0u64, 0u64);
                while !s2.load(Ordering::Relaxed) {
                    let n = u2.load(Ordering::Acquire);
                    if n == seen {
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                    seen = n;
                    {
                        let q = q2.lock().unwrap_or_else(|p| p.into_inner());
                        plant.data_mut().qpos_mut().copy_from_slice(&q);
                    }
                    plant.data_mut().forward();
                    for cam in &mut cams {
                        cam.render_frame(&mut plant, &mut frame)
                            .map_err(|e| e.to_string())?;
                        if publ.publish(&frame).is_ok() {
                            published += 1;
                        }
                    }
                }
                Ok(published)
            })
            .map_err(|e| e.to_string())?;
        ready_rx
            .recv_timeout(Duration::from_secs(60))
            .map_err(|_| "the camera thread did not start".to_string())??;
        Ok(Self {
            qpos,
            updates,
            stop,
            thread: Some(thread),
            every_steps: ((1.0 / hz) / dt).round().max(1.0) as u64,
        })
    }

    /// Offers the physics state of step `tick`; takes it every `every_steps` steps if the renderer is not reading.
    fn offer(&self, tick: u64, plant: &MujocoPlant) {
        if !tick.is_multiple_of(self.every_steps) {
            return;
        }
        if let Ok(mut q) = self.qpos.try_lock() {
            let src = plant.data().qpos();
            if q.len() == src.len() {
                q.copy_from_slice(src);
                self.updates.fetch_add(1, Ordering::Release);
            }
        }
    }

    /// Stops the render thread; returns the frames it published.
    pub fn finish(mut self) -> Result<u64, String> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| "the camera thread panicked".to_string())?,
            None => Ok(0),
        }
    }
}

/// Robot-like sensing (`sim --sensing robot`): the state carries what the G1 measures — IMU with a MEMS IMU's
/// noise and bias, noisy encoders ([`kino_estimator::sensors`]) — and the root pose, base velocity and foot
/// contacts the estimator makes of them; MuJoCo's truth goes to the ground-truth topic only.
pub struct RobotSensing {
    sensors: SimulatedSensors,
    est: Estimator,
    truth: RobotState,
    /// The physics step of the last update: the backend republishes the same state until physics steps.
    last_tick: Option<u64>,
    published: RobotState,
}

impl RobotSensing {
    /// The G1's estimator with the default noise models, biases drawn from `seed`; the world frame's origin is the
    /// pelvis's start position on the ground (`start_xy`), as on the robot.
    pub fn new(seed: u64, start_xy: [f64; 2]) -> Result<Self, kino_estimator::EstimatorError> {
        let mut est = Estimator::g1(EstimatorConfig::default())?;
        est.reset(start_xy);
        Ok(Self {
            sensors: SimulatedSensors::new(seed, ImuNoise::default(), EncoderNoise::default()),
            est,
            truth: RobotState::default(),
            last_tick: None,
            published: RobotState::default(),
        })
    }

    /// Counts of accepted and refused samples.
    pub fn counters(&self) -> kino_estimator::Counters {
        *self.est.counters()
    }

    /// Replaces the truth in `s` (written by the plant) with the sensors' readings and the estimate.
    fn sense(&mut self, plant: &MujocoPlant, s: &mut RobotState) {
        self.truth = *s;
        if self.last_tick == Some(plant.tick()) {
            // No physics step since: the same readings (the estimator refuses a sample that is not newer).
            let (header, flags) = (s.header, s.flags);
            *s = self.published;
            s.header = header;
            s.flags = (flags & !(state_flags::GROUND_TRUTH | state_flags::ESTIMATED))
                | (self.published.flags & state_flags::ESTIMATED);
            return;
        }
        self.last_tick = Some(plant.tick());
        let f3 = |a: [f32; 3]| a.map(f64::from);
        let (imu_q, gyro) = plant.imu();
        let reading = self.sensors.imu(plant.timestep(), imu_q, gyro, f3(s.accel));
        let (q, dq) = plant.joint_state();
        let (q, dq) = self.sensors.encoders(&q, &dq);
        let sample = Sample {
            time_s: plant.time(),
            imu_quat: reading.quat,
            gyro: reading.gyro,
            accel: reading.accel,
            q,
            dq,
            contact: None,
        };
        let _ = self.est.update(&sample);
        // What the robot reports: the IMU and the encoders as measured.
        s.imu_quat = reading.quat.map(|v| v as f32);
        s.base_ang_vel = reading.gyro.map(|v| v as f32);
        s.accel = reading.accel.map(|v| v as f32);
        s.q = q.map(|v| v as f32);
        s.dq = dq.map(|v| v as f32);
        // The estimate: the last good one even when this sample was refused (never the truth), flagged only when
        // this sample was accepted.
        let e = self.est.estimate();
        s.root_pos = e.root_pos.map(|v| v as f32);
        s.root_quat = e.root_quat.map(|v| v as f32);
        s.base_lin_vel = e.base_lin_vel.map(|v| v as f32);
        s.foot_contact = e.foot_contact.map(u8::from);
        s.flags &= !state_flags::GROUND_TRUTH;
        e.write_to(s);
        self.published = *s;
    }
}

pub struct MujocoBackend {
    camera: Option<CameraFeed>,
    sensing: Option<RobotSensing>,
    plant: MujocoPlant,
    /// Stale / invalid commands and the supervisor's override → damping, on simulated time (steps × dt).
    guard: CommandGuard,
    dt_ns: u64,
    damping: bool,
    damp_cmd: JointCommand,
}

impl MujocoBackend {
    pub fn new(plant: MujocoPlant, cfg: MujocoBackendConfig) -> Self {
        let dt = plant.timestep();
        let damp_cmd = JointCommand {
            kd: [cfg.damping_kd; NUM_JOINTS],
            ..Default::default()
        };
        let dt_ns = (dt * 1e9).round() as u64;
        // Stale after whole steps: more than ⌈limit / dt⌉ steps without a command. Physics waits for the first
        // command, so there is nothing to damp before it.
        let stale_steps = (cfg.command_stale_ms * 1e-3 / dt).ceil() as u64;
        Self {
            guard: CommandGuard::new(stale_steps * dt_ns, false),
            dt_ns,
            plant,
            camera: None,
            sensing: None,
            damping: false,
            damp_cmd,
        }
    }

    pub fn plant(&self) -> &MujocoPlant {
        &self.plant
    }

    /// Publish the camera with this feed.
    pub fn set_camera(&mut self, feed: CameraFeed) {
        self.camera = Some(feed);
    }

    /// Publish robot-like sensing and the estimate instead of the truth (which goes to the ground-truth topic).
    pub fn set_sensing(&mut self, sensing: RobotSensing) {
        self.sensing = Some(sensing);
    }

    pub fn sensing(&self) -> Option<&RobotSensing> {
        self.sensing.as_ref()
    }

    /// Removes the camera feed (to stop it).
    pub fn take_camera(&mut self) -> Option<CameraFeed> {
        self.camera.take()
    }
}

impl Backend for MujocoBackend {
    fn dt(&self) -> f64 {
        self.plant.timestep()
    }

    fn write_state(&mut self, s: &mut RobotState, lockstep: bool) {
        self.plant.write_state(s);
        if let Some(sense) = &mut self.sensing {
            sense.sense(&self.plant, s);
        }
        if lockstep {
            s.flags |= state_flags::LOCKSTEP;
        }
        if self.damping {
            s.flags |= state_flags::BACKEND_DAMPING;
        }
    }

    fn ground_truth(&self) -> Option<&RobotState> {
        self.sensing.as_ref().map(|s| &s.truth)
    }

    fn write_object(&mut self, o: &mut ObjectState) -> bool {
        match self.plant.object_state() {
            Some(s) => {
                *o = s;
                true
            }
            None => false,
        }
    }

    fn set_override_damping(&mut self, on: bool) {
        self.guard.set_override(on);
    }

    fn apply_command(&mut self, cmd: &JointCommand) {
        // A non-finite command is refused by the plant too (the previous one would stay latched); the backend damps.
        let valid = CommandCheck::of(cmd) == CommandCheck::Valid;
        self.guard.on_command(self.plant.tick() * self.dt_ns, valid);
        if valid {
            self.plant.apply_command(cmd);
        }
    }

    fn step(&mut self) {
        let damping = self
            .guard
            .damp_cause(self.plant.tick() * self.dt_ns)
            .is_some();
        if damping {
            self.plant.apply_command(&self.damp_cmd);
        }
        self.damping = damping;
        self.plant.step();
        if let Some(c) = &self.camera {
            c.offer(self.plant.tick(), &self.plant);
        }
    }

    fn backend_damping(&self) -> bool {
        self.damping
    }

    fn waits_for_first_command(&self) -> bool {
        true
    }
}
