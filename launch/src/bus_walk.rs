//! `kino sim bus-walk`: the `sim` process (MuJoCo backend) driven by the `control` process over the bus, the
//! policy walking to a goal pose published on the bus; optionally with misbehaving neighbours beside it.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use ipc_schemas::geom::{quat_tilt, quat_yaw_of, wrap_pi, yaw_quat_f32};
use ipc_schemas::{ControlMode, ControlStatus, Goal, RobotState};
use serde::Serialize;

use crate::child::{self, scratch_dir, unique_root, ChildError, Launch};
use crate::report::{read_report, BackendReport, ControlReport, LoopReport};

/// What to walk.
#[derive(Debug, Clone)]
pub struct BusWalk {
    /// Scene MJCF (a complete model, or a project scene with `robot`).
    pub model: PathBuf,
    pub robot: Option<PathBuf>,
    pub robot_config: Option<PathBuf>,
    pub policy: PathBuf,
    pub contract: PathBuf,
    /// Goal root pose x, y, yaw (world frame).
    pub goal: [f64; 3],
    /// Simulated seconds (stand-up included).
    pub seconds: f64,
    pub lockstep: bool,
    /// Control configuration (default: the short stand-up of runtime/sim_mujoco/scenes/control_sim.toml).
    pub control_config: Option<PathBuf>,
    /// `control --held-gains`.
    pub held_gains: Option<String>,
}

/// Why a walk produced no report.
#[derive(Debug, thiserror::Error)]
pub enum BusWalkError {
    #[error("--seconds must be positive")]
    Seconds,
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Bus(#[from] kino_bus::BusError),
    #[error(transparent)]
    Child(#[from] ChildError),
    #[error("the MuJoCo backend published no robot state within 20 s")]
    NoState,
    #[error("the walk did not reach {seconds} simulated seconds within {wall_s:.0} s of wall time (at {at_s:.1} s)")]
    TimedOut {
        seconds: f64,
        wall_s: f64,
        at_s: f64,
    },
    #[error("the neighbours beside the walk failed: {0}")]
    Neighbours(String),
}

/// `kino sim bus-walk --json`.
#[derive(Debug, Clone, Serialize)]
pub struct BusWalkReport {
    pub fell: bool,
    pub fall_time_s: Option<f64>,
    pub min_pelvis_z_m: f64,
    pub max_tilt_deg: f64,
    pub start: [f64; 3],
    pub final_pose: [f64; 3],
    pub displacement_m: [f64; 2],
    pub yaw_change_rad: f64,
    pub distance_to_goal_m: f64,
    pub policy_entered_at_s: Option<f64>,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub state_samples_seen: u64,
    pub lockstep: bool,
    pub fault_helper_kills: u64,
    pub control: Option<LoopReport>,
    pub sim: Option<BackendReport>,
}

/// A thread of misbehaving neighbours on the walk's root for the given seconds, returning a count of kills.
pub type Neighbours = Box<dyn FnOnce(String, f64) -> Result<u64, String> + Send>;

const DT: f64 = 0.002;

/// Runs the walk; `neighbours` (the fault helpers) run beside it for the walk's length + 5 s.
pub fn bus_walk(
    a: &BusWalk,
    neighbours: Option<Neighbours>,
) -> Result<BusWalkReport, BusWalkError> {
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err(BusWalkError::Seconds);
    }
    let [gx, gy, gyaw] = a.goal;
    let root = unique_root("buswalk");
    let dir = scratch_dir("bus-walk", &root)?;
    let (sim_json, ctl_json) = (dir.join("sim.json"), dir.join("control.json"));
    let bus = kino_bus::Bus::new(&root, "bus-walk", ipc_schemas::source::TEST)?;
    let mut goal_pub = bus.publisher::<Goal>()?;
    let mut state_sub = bus.subscriber::<RobotState>()?;
    let mut status_sub = bus.subscriber::<ControlStatus>()?;

    let mut sim = Launch::project("sim")?
        .root(&root)
        .args(["--backend", "mujoco", "--scene"])
        .arg(&a.model)
        .arg("--report-json")
        .arg(&sim_json);
    if let Some(r) = &a.robot {
        sim = sim.arg("--robot").arg(r);
    }
    if let Some(r) = &a.robot_config {
        sim = sim.arg("--robot-config").arg(r);
    }
    if a.lockstep {
        sim = sim.arg("--lockstep");
    }
    let mut sim = sim.quiet().spawn()?;
    // The robot as the backend first reports it (held by the scene's hold gains until commands arrive).
    let t_wait = Instant::now();
    let first = loop {
        if state_sub.poll() {
            if let Some(s) = state_sub.latest() {
                break *s;
            }
        }
        if t_wait.elapsed() > Duration::from_secs(20) {
            child::stop_all(&mut [&mut sim]);
            return Err(BusWalkError::NoState);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let start = [
        f64::from(first.root_pos[0]),
        f64::from(first.root_pos[1]),
        quat_yaw_of(&first.root_quat),
    ];
    goal_pub.publish(&Goal {
        goal_id: 1,
        root_pos: [gx as f32, gy as f32, first.root_pos[2]],
        root_quat: yaw_quat_f32(gyaw),
        q: first.q,
        ..Default::default()
    })?;

    let config = a
        .control_config
        .clone()
        .unwrap_or_else(|| kino_sim_mujoco::scenes_dir().join("control_sim.toml"));
    let mut ctl = Launch::project("control")?
        .root(&root)
        .arg("--policy")
        .arg(&a.policy)
        .arg("--policy-contract")
        .arg(&a.contract)
        .arg("--report-json")
        .arg(&ctl_json)
        .arg("--config")
        .arg(&config)
        .args(["--cpu", &kino_rt::num_cpus().saturating_sub(1).to_string()]);
    if let Some(h) = &a.held_gains {
        ctl = ctl.args(["--held-gains", h]);
    }
    if a.lockstep {
        // A lockstep loop waits for each state by polling: no FIFO priority, which would starve the backend.
        ctl = ctl.args(["--lockstep", "--priority", "0"]);
    }
    let mut ctl = ctl.quiet().spawn()?;

    let wall_limit = Duration::from_secs_f64(a.seconds * 4.0 + 60.0);
    let faults = neighbours.map(|f| {
        let (root, secs) = (root.clone(), a.seconds + 5.0);
        std::thread::spawn(move || f(root, secs))
    });
    let t0 = Instant::now();
    let (mut min_z, mut max_tilt, mut fall_s) = (f64::INFINITY, 0.0f64, None::<f64>);
    let mut last = first;
    let mut policy_at_s = None;
    let mut samples = 0u64;
    let timed_out = loop {
        // Control subscribes after the goal was sent: it gets it when it connects.
        goal_pub.refresh();
        if status_sub.poll() {
            if let Some(st) = status_sub.latest() {
                if policy_at_s.is_none() && st.mode == ControlMode::Policy as u32 {
                    policy_at_s = Some(last.tick as f64 * DT);
                }
            }
        }
        if state_sub.poll() {
            if let Some(s) = state_sub.latest() {
                last = *s;
                samples += 1;
                let z = f64::from(s.root_pos[2]);
                let tilt = quat_tilt(&s.root_quat.map(f64::from));
                min_z = min_z.min(z);
                max_tilt = max_tilt.max(tilt);
                if fall_s.is_none() && (z < 0.5 || tilt > 60f64.to_radians()) {
                    fall_s = Some(s.tick as f64 * DT);
                }
            }
        }
        if last.tick as f64 * DT >= a.seconds {
            break false;
        }
        if t0.elapsed() > wall_limit {
            break true;
        }
        std::thread::sleep(Duration::from_micros(500));
    };
    let wall_s = t0.elapsed().as_secs_f64();
    child::stop_all(&mut [&mut ctl, &mut sim]);
    let kills = match faults {
        Some(h) => h
            .join()
            .map_err(|_| BusWalkError::Neighbours("the thread panicked".into()))?
            .map_err(BusWalkError::Neighbours)?,
        None => 0,
    };
    if timed_out {
        return Err(BusWalkError::TimedOut {
            seconds: a.seconds,
            wall_s: wall_limit.as_secs_f64(),
            at_s: last.tick as f64 * DT,
        });
    }
    let (x1, y1) = (f64::from(last.root_pos[0]), f64::from(last.root_pos[1]));
    let yaw1 = quat_yaw_of(&last.root_quat);
    Ok(BusWalkReport {
        fell: fall_s.is_some(),
        fall_time_s: fall_s,
        min_pelvis_z_m: min_z,
        max_tilt_deg: max_tilt.to_degrees(),
        start,
        final_pose: [x1, y1, yaw1],
        displacement_m: [x1 - start[0], y1 - start[1]],
        yaw_change_rad: wrap_pi(yaw1 - start[2]),
        distance_to_goal_m: ((gx - x1).powi(2) + (gy - y1).powi(2)).sqrt(),
        policy_entered_at_s: policy_at_s,
        sim_seconds: last.tick as f64 * DT,
        wall_seconds: wall_s,
        state_samples_seen: samples,
        lockstep: a.lockstep,
        fault_helper_kills: kills,
        control: read_report::<ControlReport>(&ctl_json)
            .ok()
            .map(|c| c.loop_report),
        sim: read_report(&sim_json).ok(),
    })
}
