//! Third-person RGB camera, rendered offscreen by MuJoCo's renderer (mujoco-rs `renderer`: a headless EGL
//! context; on a machine without a GPU Mesa's llvmpipe software rasteriser draws it). Published on the camera
//! topic at a low rate for the VLM.
//!
//! The renderer is `!Send` (its GL context is current on the thread that made it): build the [`Camera`] on the
//! thread that renders. Set `LP_NUM_THREADS=1` in the environment of the sim process so llvmpipe does not
//! compete with the control loop for cores (shared/notes/mujoco_rendering.md §6).
use crate::{MujocoPlant, SimError};
use ipc_schemas::{CameraFrame, CAMERA_MAX_BYTES};
use mujoco_rs::prelude::MjvCamera;
use mujoco_rs::renderer::MjRenderer;
use std::path::Path;

/// Size and placement of the third-person camera (a free camera that follows the pelvis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraConfig {
    pub width: u32,
    pub height: u32,
    /// Distance from the look-at point, m.
    pub distance: f64,
    /// Degrees, MuJoCo convention (azimuth about world z, elevation negative = looking down).
    pub azimuth: f64,
    pub elevation: f64,
    /// Look-at point relative to the pelvis position (world frame), m.
    pub lookat_offset: [f64; 3],
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            width: 320,
            height: 240,
            distance: 3.0,
            azimuth: 135.0,
            elevation: -20.0,
            lookat_offset: [0.0, 0.0, -0.2],
        }
    }
}

/// An offscreen renderer of a plant's scene.
pub struct Camera {
    renderer: MjRenderer,
    cfg: CameraConfig,
}

impl Camera {
    /// Make the GL context and the renderer for the plant's model.
    pub fn new(plant: &MujocoPlant, cfg: CameraConfig) -> Result<Self, SimError> {
        let g = &plant.model().vis().global;
        let (offw, offh) = (g.offwidth as u32, g.offheight as u32);
        // MuJoCo silently renders only a corner of a frame larger than the model's offscreen buffer.
        if cfg.width == 0 || cfg.height == 0 || cfg.width > offw || cfg.height > offh {
            return Err(SimError::Render(format!(
                "{}x{} does not fit the model's offscreen buffer {offw}x{offh} (<visual><global offwidth/offheight>)",
                cfg.width, cfg.height
            )));
        }
        if (cfg.width * cfg.height * 3) as usize > CAMERA_MAX_BYTES {
            return Err(SimError::Render(format!(
                "{}x{} exceeds the camera topic's {CAMERA_MAX_BYTES} bytes",
                cfg.width, cfg.height
            )));
        }
        let renderer = MjRenderer::builder()
            .width(cfg.width)
            .height(cfg.height)
            .rgb(true)
            .depth(false)
            .camera(MjvCamera::new_free(plant.model()))
            .build(plant.model())
            .map_err(|e| SimError::Render(e.to_string()))?;
        Ok(Camera { renderer, cfg })
    }

    pub fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Bytes of one RGB image.
    pub fn frame_bytes(&self) -> usize {
        (self.cfg.width * self.cfg.height * 3) as usize
    }

    /// Render the plant's current state into `buf` (RGB8, rows top to bottom, `width * 3` bytes per row).
    pub fn render_rgb(&mut self, plant: &mut MujocoPlant, buf: &mut [u8]) -> Result<(), SimError> {
        let want = self.frame_bytes();
        if buf.len() < want {
            return Err(SimError::BufferSize {
                got: buf.len(),
                want,
            });
        }
        let (root, _) = plant.root_pose();
        let cam = self.renderer.camera_mut();
        cam.lookat = [
            root[0] + self.cfg.lookat_offset[0],
            root[1] + self.cfg.lookat_offset[1],
            root[2] + self.cfg.lookat_offset[2],
        ];
        cam.distance = self.cfg.distance;
        cam.azimuth = self.cfg.azimuth;
        cam.elevation = self.cfg.elevation;
        // sync_data before render: MuJoCo aborts when a scene with geoms is drawn without an update.
        self.renderer
            .sync_data(plant.data_mut())
            .map_err(|e| SimError::Render(e.to_string()))?;
        self.renderer
            .render()
            .map_err(|e| SimError::Render(e.to_string()))?;
        let rgb = self
            .renderer
            .rgb_flat()
            .ok_or_else(|| SimError::Render("RGB rendering is off".into()))?;
        buf[..want].copy_from_slice(&rgb[..want]);
        Ok(())
    }

    /// Render into a camera-topic message (in place, e.g. into a loaned sample).
    pub fn render_frame(
        &mut self,
        plant: &mut MujocoPlant,
        frame: &mut CameraFrame,
    ) -> Result<(), SimError> {
        self.render_rgb(plant, &mut frame.data)?;
        frame.width = self.cfg.width;
        frame.height = self.cfg.height;
        Ok(())
    }
}

/// Write an RGB8 image as PNG.
pub fn save_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), SimError> {
    let want = (width * height * 3) as usize;
    if rgb.len() < want {
        return Err(SimError::BufferSize {
            got: rgb.len(),
            want,
        });
    }
    let file = std::fs::File::create(path).map_err(|source| SimError::Io {
        path: path.into(),
        source,
    })?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header()?;
    w.write_image_data(&rgb[..want])?;
    w.finish()?;
    Ok(())
}
