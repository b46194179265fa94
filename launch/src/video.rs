//! The demo's video: the recorded run (robot states and the object's pose from physics, as MuJoCo produced them)
//! shown in the task scene and rendered from the third-person camera into an animated GIF
//! ([`kino_sim_mujoco::replay`]). Rendered after the run, from the recording, so the run itself pays nothing for it.

use std::path::{Path, PathBuf};

use ipc_schemas::{ObjectState, RobotState, Topic};
use kino_bus::tap::Sample;
use kino_sim_mujoco::replay::Replay;
use kino_sim_mujoco::{CameraConfig, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
use serde::{Deserialize, Serialize};

use crate::scenario::MujocoFiles;

/// Frames per second of robot time, and how much faster than robot time the GIF plays.
pub const FPS: f64 = 5.0;
pub const SPEED: f64 = 2.0;
/// Rate of the robot state's tick counter (MuJoCo's 2 ms step), Hz.
const TICK_HZ: f64 = 500.0;

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("reading the recording {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: kino_recorder::read::ReadError,
    },
    #[error("the recording {} holds no robot state", .0.display())]
    Empty(PathBuf),
    #[error("rendering: {0}")]
    Render(#[from] kino_sim_mujoco::SimError),
}

/// What was written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoReport {
    pub path: String,
    pub frames: usize,
    /// Robot time covered, s.
    pub duration_s: f64,
    pub fps: f64,
    pub speed: f64,
    pub wall_s: f64,
}

/// Figures of the run read from its recording: what the backend reported, never a goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunFigures {
    /// Lowest pelvis height after the stand-up, m.
    pub pelvis_min_m: f64,
    /// The pelvis went below [`FALLEN_BELOW_M`].
    pub fell: bool,
    /// Highest object centre minus its first recorded height, m (`None`: no object state).
    pub object_lift_max_m: Option<f64>,
}

/// A pelvis below this height is a fall, m (the whole-body controller crouches to 0.37–0.45 m by design).
pub const FALLEN_BELOW_M: f64 = 0.3;

/// Reads the run's figures from `recording` and, with `video` (the MuJoCo files and the GIF path), renders it.
pub fn from_recording(
    recording: &Path,
    video: Option<(&MujocoFiles, &Path)>,
) -> Result<(RunFigures, Option<VideoReport>), VideoError> {
    let t0 = std::time::Instant::now();
    let msgs = kino_recorder::read::bus_messages(
        recording,
        Some(&[Topic::RobotState, Topic::ObjectState]),
    )
    .map_err(|source| VideoError::Read {
        path: recording.to_path_buf(),
        source,
    })?;
    // One (state, latest object) pair per 1/FPS s of robot time.
    let mut frames: Vec<(RobotState, Option<ObjectState>)> = Vec::new();
    let mut object = None;
    let (mut next_tick, step) = (None::<u64>, (TICK_HZ / FPS) as u64);
    let (mut pelvis_min, mut z0, mut z_max) = (f64::INFINITY, None::<f64>, f64::NEG_INFINITY);
    for m in &msgs {
        match &m.sample {
            Sample::ObjectState(o) => {
                object = Some(*o);
                if o.valid != 0 {
                    let z = f64::from(o.pos[2]);
                    z0.get_or_insert(z);
                    z_max = z_max.max(z);
                }
            }
            Sample::RobotState(s) => {
                // After the stand-up (the robot starts on the floor in some scenes): from the first second on.
                if s.tick as f64 >= TICK_HZ {
                    pelvis_min = pelvis_min.min(f64::from(s.root_pos[2]));
                }
                let due = next_tick.is_none_or(|t| s.tick >= t);
                if due {
                    frames.push((*s, object));
                    next_tick = Some(s.tick + step);
                }
            }
            _ => {}
        }
    }
    let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
        return Err(VideoError::Empty(recording.to_path_buf()));
    };
    let duration_s = (last.0.tick - first.0.tick) as f64 / TICK_HZ;
    let figures = RunFigures {
        pelvis_min_m: pelvis_min,
        fell: pelvis_min < FALLEN_BELOW_M,
        object_lift_max_m: z0.map(|z| z_max - z),
    };
    let Some((files, out)) = video else {
        return Ok((figures, None));
    };
    let plant = MujocoPlant::load(
        &SceneSpec::with_robot(&files.scene, &files.robot),
        RobotConfig::default(),
        PlantOptions {
            cheap_rendering: true,
            ..PlantOptions::default()
        },
    )?;
    let mut replay = Replay::new(plant, CameraConfig::default())?;
    // A SIGINT / SIGTERM while rendering ends the video where it is (the frames so far are a valid GIF).
    let stop = kino_rt::signals::stop_flag();
    let n = replay.write_gif(
        out,
        frames
            .iter()
            .take_while(|_| !stop.load(std::sync::atomic::Ordering::Relaxed))
            .map(|(s, o)| (s, o.as_ref())),
        FPS,
        SPEED,
    )?;
    let report = VideoReport {
        path: out.display().to_string(),
        frames: n,
        duration_s,
        fps: FPS,
        speed: SPEED,
        wall_s: t0.elapsed().as_secs_f64(),
    };
    Ok((figures, Some(report)))
}
