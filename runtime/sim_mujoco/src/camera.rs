//! RGB cameras rendered offscreen by MuJoCo's renderer (mujoco-rs `renderer`: a headless EGL context; on a
//! machine without a GPU Mesa's llvmpipe software rasteriser draws it), published on the camera topic at a low
//! rate: the third-person view (for the VLM) and the G1's head camera (the D435 on the torso link, placed by the
//! project's description: site `d435_link`).
//!
//! The renderer is `!Send` (its GL context is current on the thread that made it): build the [`Camera`] on the
//! thread that renders. Set `LP_NUM_THREADS=1` in the environment of the sim process so llvmpipe does not
//! compete with the control loop for cores (shared/notes/mujoco_rendering.md §6).
use crate::{MujocoPlant, SimError};
use ipc_schemas::{camera_id, CameraFrame, CAMERA_MAX_BYTES};
use kino_robot::head_camera::HeadCamera;
use kino_robot::Model;
use mujoco_rs::prelude::MjvCamera;
use mujoco_rs::renderer::MjRenderer;
use std::path::Path;

/// Which view a [`Camera`] renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraView {
    /// A free camera that follows the pelvis (distance, azimuth, elevation, look-at offset below).
    ThirdPerson,
    /// The head camera: at the description's `d435_link` site, looking along its x axis (47.6° down from the
    /// torso's forward axis on the G1), no roll; the placement fields below are unused.
    Head,
}

/// Size and placement of a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraConfig {
    pub view: CameraView,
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
            view: CameraView::ThirdPerson,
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
    /// The head view: the description's head camera.
    head: Option<HeadCamera>,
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
        let mut renderer = MjRenderer::builder()
            .width(cfg.width)
            .height(cfg.height)
            .rgb(true)
            .depth(false)
            .camera(MjvCamera::new_free(plant.model()))
            .build(plant.model())
            .map_err(|e| SimError::Render(e.to_string()))?;
        // Collision geoms too (group 3, hidden by MuJoCo's default): the G1 model without meshes has no others, and
        // without them the robot is invisible in the VLM's image and the video.
        renderer.opts_mut().geomgroup[3] = 1;
        let head = match cfg.view {
            CameraView::ThirdPerson => None,
            CameraView::Head => Some(
                HeadCamera::new(Model::g1())
                    .map_err(|e| SimError::Render(format!("the head camera's site: {e}")))?,
            ),
        };
        Ok(Camera {
            renderer,
            cfg,
            head,
        })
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
        let (lookat, distance, azimuth, elevation) = match &mut self.head {
            None => {
                let (root, _) = plant.root_pose();
                let o = self.cfg.lookat_offset;
                (
                    [root[0] + o[0], root[1] + o[1], root[2] + o[2]],
                    self.cfg.distance,
                    self.cfg.azimuth,
                    self.cfg.elevation,
                )
            }
            Some(head) => {
                // A free camera at distance d from its look-at point, looking along (azimuth, elevation): put it
                // at the camera's eye and look along the site's x axis.
                let (eye, dir) = head.eye(&plant.configuration().0);
                let d = 1.0;
                let at = eye + d * dir;
                (
                    at.to_array(),
                    d,
                    dir.y.atan2(dir.x).to_degrees(),
                    dir.z.clamp(-1.0, 1.0).asin().to_degrees(),
                )
            }
        };
        let cam = self.renderer.camera_mut();
        cam.lookat = lookat;
        cam.distance = distance;
        cam.azimuth = azimuth;
        cam.elevation = elevation;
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
        frame.camera = match self.cfg.view {
            CameraView::ThirdPerson => camera_id::THIRD_PERSON,
            CameraView::Head => camera_id::HEAD,
        };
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
