//! Body positions per frame: the input of the saliency pipeline.
//!
//! The pipeline only needs world positions of a few bodies per frame. [`BodyKinematics`] is that seam: the G1
//! implementation ([`G1Kinematics`]) runs `kino_robot`'s forward kinematics; tests feed synthetic trajectories
//! straight into [`BodyTracks`].

use kino_robot::{Frame, Kinematics, Model, NUM_JOINTS};

use crate::clip::Clip;

/// The bodies BeyondMimic tracks (`shared/robots/g1/README.md`): the default body set of Γ(t).
pub const DEFAULT_BODIES: [&str; 14] = [
    "pelvis",
    "left_hip_roll_link",
    "left_knee_link",
    "left_ankle_roll_link",
    "right_hip_roll_link",
    "right_knee_link",
    "right_ankle_roll_link",
    "torso_link",
    "left_shoulder_roll_link",
    "left_elbow_link",
    "left_wrist_yaw_link",
    "right_shoulder_roll_link",
    "right_elbow_link",
    "right_wrist_yaw_link",
];

/// Default left-leg bodies of the periodic-leg filter (a subset of [`DEFAULT_BODIES`]).
pub const DEFAULT_LEFT_LEG: [&str; 3] = [
    "left_hip_roll_link",
    "left_knee_link",
    "left_ankle_roll_link",
];
/// Default right-leg bodies of the periodic-leg filter.
pub const DEFAULT_RIGHT_LEG: [&str; 3] = [
    "right_hip_roll_link",
    "right_knee_link",
    "right_ankle_roll_link",
];

/// World positions of named bodies, frame-major: `pos[t * bodies.len() + j]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyTracks {
    pub bodies: Vec<String>,
    pub frames: usize,
    pub pos: Vec<[f64; 3]>,
}

impl BodyTracks {
    pub fn new(bodies: Vec<String>) -> BodyTracks {
        BodyTracks {
            bodies,
            frames: 0,
            pos: Vec::new(),
        }
    }

    /// Positions of every body at frame `t`.
    pub fn frame(&self, t: usize) -> &[[f64; 3]] {
        let n = self.bodies.len();
        &self.pos[t * n..(t + 1) * n]
    }

    pub fn push_frame(&mut self, p: &[[f64; 3]]) {
        assert_eq!(p.len(), self.bodies.len(), "one position per body");
        self.pos.extend_from_slice(p);
        self.frames += 1;
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b == name)
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BodiesError {
    #[error("unknown body {0:?} (not in the kinematic model)")]
    UnknownBody(String),
}

/// Something that turns a robot pose into body positions.
pub trait BodyKinematics {
    /// Resolve body names once; the returned handle is passed to [`BodyKinematics::positions`].
    fn select(&self, bodies: &[String]) -> Result<Vec<usize>, BodiesError>;
    /// World positions of the selected bodies for one pose (root position, root quaternion w,x,y,z, joints).
    fn positions(
        &mut self,
        root_pos: [f64; 3],
        root_quat: [f64; 4],
        q: &[f64; NUM_JOINTS],
        sel: &[usize],
        out: &mut [[f64; 3]],
    );
}

/// Forward kinematics of the project's G1 model.
pub struct G1Kinematics {
    model: Model,
    kin: Kinematics,
    qpos: Vec<f64>,
}

impl G1Kinematics {
    pub fn new() -> G1Kinematics {
        G1Kinematics::from_model(Model::g1())
    }

    pub fn from_model(model: Model) -> G1Kinematics {
        let kin = model.kinematics();
        let qpos = model.qpos_zero();
        G1Kinematics { model, kin, qpos }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Run FK for a pose and return the workspace (for callers needing sites, e.g. soles).
    pub fn forward(
        &mut self,
        root_pos: [f64; 3],
        root_quat: [f64; 4],
        q: &[f64; NUM_JOINTS],
    ) -> &Kinematics {
        self.qpos[..3].copy_from_slice(&root_pos);
        self.qpos[3..7].copy_from_slice(&root_quat);
        self.qpos[7..7 + NUM_JOINTS].copy_from_slice(q);
        self.model.forward(&self.qpos, &mut self.kin);
        &self.kin
    }

    /// World position of a named frame (body or site) for a pose.
    pub fn frame_position(
        &mut self,
        frame: Frame,
        root_pos: [f64; 3],
        root_quat: [f64; 4],
        q: &[f64; NUM_JOINTS],
    ) -> [f64; 3] {
        self.forward(root_pos, root_quat, q);
        let (p, _) = self.model.frame_pose(&self.kin, frame);
        [p.x, p.y, p.z]
    }
}

impl Default for G1Kinematics {
    fn default() -> Self {
        G1Kinematics::new()
    }
}

impl BodyKinematics for G1Kinematics {
    fn select(&self, bodies: &[String]) -> Result<Vec<usize>, BodiesError> {
        bodies
            .iter()
            .map(|b| {
                self.model
                    .body(b)
                    .ok_or_else(|| BodiesError::UnknownBody(b.clone()))
            })
            .collect()
    }

    fn positions(
        &mut self,
        root_pos: [f64; 3],
        root_quat: [f64; 4],
        q: &[f64; NUM_JOINTS],
        sel: &[usize],
        out: &mut [[f64; 3]],
    ) {
        self.forward(root_pos, root_quat, q);
        for (o, &b) in out.iter_mut().zip(sel) {
            let p = self.kin.body_pos[b];
            *o = [p.x, p.y, p.z];
        }
    }
}

/// Body positions of a whole clip.
pub fn tracks_from_clip<K: BodyKinematics>(
    clip: &Clip,
    fk: &mut K,
    bodies: &[String],
) -> Result<BodyTracks, BodiesError> {
    let sel = fk.select(bodies)?;
    let mut tracks = BodyTracks::new(bodies.to_vec());
    tracks.pos.reserve(clip.frames() * bodies.len());
    let mut buf = vec![[0.0; 3]; bodies.len()];
    for t in 0..clip.frames() {
        fk.positions(
            clip.root_pos[t],
            clip.root_quat[t],
            &clip.q[t],
            &sel,
            &mut buf,
        );
        tracks.push_frame(&buf);
    }
    Ok(tracks)
}
