//! Rendering a recorded run: the robot's and the object's recorded poses shown in the scene, one frame every
//! `1 / fps` seconds of robot time, from the third-person camera, written as an animated GIF a person can watch.
//! The plant here only shows poses; it is never stepped (the run's physics happened in the `sim` process).

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use ipc_schemas::{ObjectState, RobotState};

use crate::{Camera, CameraConfig, MujocoPlant, SimError};

/// A scene that shows recorded poses.
pub struct Replay {
    plant: MujocoPlant,
    camera: Camera,
    rgb: Vec<u8>,
}

impl Replay {
    /// Renders with `camera` (its third-person view follows the recorded pelvis).
    pub fn new(plant: MujocoPlant, camera: CameraConfig) -> Result<Self, SimError> {
        let camera = Camera::new(&plant, camera)?;
        let rgb = vec![0; camera.frame_bytes()];
        Ok(Self { plant, camera, rgb })
    }

    /// One RGB frame (rows top to bottom) of this state and object pose.
    pub fn render(
        &mut self,
        state: &RobotState,
        object: Option<&ObjectState>,
    ) -> Result<&[u8], SimError> {
        self.plant.show(state, object);
        self.camera.render_rgb(&mut self.plant, &mut self.rgb)?;
        Ok(&self.rgb)
    }

    /// Writes `frames` (robot state, latest object state) as a GIF at `fps` frames per second of robot time,
    /// played `speed` times faster.
    pub fn write_gif<'a>(
        &mut self,
        path: &Path,
        frames: impl IntoIterator<Item = (&'a RobotState, Option<&'a ObjectState>)>,
        fps: f64,
        speed: f64,
    ) -> Result<usize, SimError> {
        let io = |e: std::io::Error| SimError::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| SimError::Render(format!("GIF: {e}")))?;
        let (w, h) = (self.camera.config().width, self.camera.config().height);
        let delay = Delay::from_numer_denom_ms((1000.0 / (fps * speed)).round() as u32, 1);
        let mut n = 0;
        for (s, o) in frames {
            let rgb = self.render(s, o)?;
            let mut img = RgbaImage::new(w, h);
            for (px, c) in img.pixels_mut().zip(rgb.chunks_exact(3)) {
                *px = image::Rgba([c[0], c[1], c[2], 255]);
            }
            enc.encode_frame(Frame::from_parts(img, 0, 0, delay))
                .map_err(|e| SimError::Render(format!("GIF: {e}")))?;
            n += 1;
        }
        Ok(n)
    }
}
