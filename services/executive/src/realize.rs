//! Realising a planner choice: retarget the library keyframe to the scene, and for locomotion expand it into
//! intermediate goals with the path planner. Over the bus, to the `retarget` and `path_planner` processes.

use std::time::Duration;

use ipc_schemas::{
    status, KeyframePose, ObjectFrame, PathRequest, PathResponse, RetargetRequest,
    RetargetResponse, Topic,
};
use kino_bus::{Bus, BusError, Client};
use kino_keyframes::library::Keyframe;

/// Why a choice could not be realised.
#[derive(Debug, thiserror::Error)]
pub enum RealizeError {
    #[error("retarget service: {0}")]
    Bus(#[from] BusError),
    #[error("retargeting {keyframe} failed (status {status}): {detail}")]
    Retarget {
        keyframe: String,
        status: u32,
        detail: String,
    },
    #[error("path planning to ({x:.2}, {y:.2}) failed (status {status}): {detail}")]
    Path {
        x: f32,
        y: f32,
        status: u32,
        detail: String,
    },
}

/// Turns library keyframes into world-frame goals.
pub trait Realizer {
    /// Retargets `kf` to `target` (the observed object or the placement target); with `use_object` false only the
    /// root is placed.
    fn retarget(
        &mut self,
        kf: &Keyframe,
        target: Option<ObjectFrame>,
        use_object: bool,
        current_root: ([f32; 3], [f32; 4]),
    ) -> Result<KeyframePose, RealizeError>;

    /// Intermediate planar goals from `start` to `goal` (x, y, yaw), the last one `goal`.
    fn plan(&mut self, start: [f32; 3], goal: [f32; 3]) -> Result<Vec<[f32; 3]>, RealizeError>;
}

/// The library keyframe as a bus pose.
pub fn library_pose(kf: &Keyframe) -> KeyframePose {
    let mut p = KeyframePose::default();
    for k in 0..3 {
        p.root_pos[k] = kf.pose.root_pos[k] as f32;
    }
    for k in 0..4 {
        p.root_quat[k] = kf.pose.root_quat[k] as f32;
    }
    for (d, s) in p.q.iter_mut().zip(kf.pose.q.iter()) {
        *d = *s as f32;
    }
    if let Some(o) = &kf.object {
        p.object_pos = o.pos.map(|v| v as f32);
        p.object_quat = o.quat.map(|v| v as f32);
        p.has_object = kf.object_held as u8;
    } else {
        p.object_quat = ipc_schemas::QUAT_IDENTITY;
    }
    p
}

/// The library keyframe's source object frame (all zero when it has none: "no object" on the bus).
pub fn source_frame(kf: &Keyframe) -> ObjectFrame {
    match &kf.object {
        Some(o) => ObjectFrame {
            pos: o.pos.map(|v| v as f32),
            quat: o.quat.map(|v| v as f32),
            half_extents: o.half_extents.map(|v| v as f32),
        },
        None => ObjectFrame::default(),
    }
}

/// Realises choices through the `retarget` and `path_planner` services.
pub struct BusRealizer {
    retarget: Client<RetargetRequest, RetargetResponse>,
    path: Client<PathRequest, PathResponse>,
    timeout: Duration,
    next_id: u64,
}

impl BusRealizer {
    pub fn new(bus: &Bus, timeout: Duration) -> Result<Self, BusError> {
        Ok(Self {
            retarget: bus.client(Topic::Retarget)?,
            path: bus.client(Topic::Path)?,
            timeout,
            next_id: 1,
        })
    }
}

impl Realizer for BusRealizer {
    fn retarget(
        &mut self,
        kf: &Keyframe,
        target: Option<ObjectFrame>,
        use_object: bool,
        current_root: ([f32; 3], [f32; 4]),
    ) -> Result<KeyframePose, RealizeError> {
        self.next_id += 1;
        let req = RetargetRequest {
            request_id: self.next_id,
            keyframe: library_pose(kf),
            source_object: source_frame(kf),
            target_object: target.unwrap_or_default(),
            current_root_pos: current_root.0,
            current_root_quat: current_root.1,
            use_object: use_object as u8,
            ..Default::default()
        };
        let resp = self.retarget.call(&req, self.timeout)?;
        if resp.status != status::OK {
            return Err(RealizeError::Retarget {
                keyframe: kf.name.clone(),
                status: resp.status,
                detail: resp
                    .error
                    .as_str()
                    .unwrap_or("<invalid error text>")
                    .to_string(),
            });
        }
        Ok(resp.keyframe)
    }

    fn plan(&mut self, start: [f32; 3], goal: [f32; 3]) -> Result<Vec<[f32; 3]>, RealizeError> {
        self.next_id += 1;
        let req = PathRequest {
            request_id: self.next_id,
            start,
            goal,
            ..Default::default()
        };
        let resp = self.path.call(&req, self.timeout)?;
        if resp.status != status::OK {
            return Err(RealizeError::Path {
                x: goal[0],
                y: goal[1],
                status: resp.status,
                detail: resp
                    .error
                    .as_str()
                    .unwrap_or("<invalid error text>")
                    .to_string(),
            });
        }
        let n = (resp.num_goals as usize).min(resp.goals.len());
        Ok(resp.goals[..n].to_vec())
    }
}
