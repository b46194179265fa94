//! The camera process's parts: a V4L2 capture device negotiated to a colour stream the perception process can
//! read, and the conversion of its frames into the bus's RGB8 [`CameraFrame`].
//!
//! On the G1 the head camera is an Intel RealSense D435 on the torso (`d435_link` of the description). Through the
//! kernel's `uvcvideo` driver its colour sensor appears as one of several `/dev/video*` nodes (the others carry
//! depth, infrared and metadata); the colour node streams YUYV 4:2:2 at 640×480 (Intel RealSense D400 datasheet,
//! rev. 9, "Color stream formats"; librealsense converts the same YUYV to RGB8 in user space). Its intrinsics are
//! calibrated per unit and are not visible through V4L2: the perception process uses the nominal ones of the
//! description (`kino_robot::head_camera`).

pub mod convert;

use convert::Layout;
use ipc_schemas::{camera_id, CameraFrame, CAMERA_MAX_BYTES};
use linuxvideo::format::{PixFormat, PixelFormat};
use linuxvideo::{BufType, CapabilityFlags, Device};
use std::io;
use std::path::{Path, PathBuf};

/// What went wrong with the camera device, naming the device.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("{path}: cannot open the camera device: {source}")]
    Open { path: PathBuf, source: io::Error },
    /// The file opened but does not answer V4L2's capability query (`VIDIOC_QUERYCAP`).
    #[error("{path}: not a V4L2 device (VIDIOC_QUERYCAP: {source})")]
    NotV4l2 { path: PathBuf, source: io::Error },
    /// A V4L2 node that cannot stream video frames (a RealSense's metadata node, an output device).
    #[error("{path}: '{card}' ({driver}) has no streaming video capture (capabilities {caps})")]
    NotCapture {
        path: PathBuf,
        card: String,
        driver: String,
        caps: String,
    },
    #[error("{path}: the driver refused {width}×{height} {fourcc}: {source}")]
    Negotiate {
        path: PathBuf,
        width: u32,
        height: u32,
        fourcc: String,
        source: io::Error,
    },
    /// The driver offered something else than was asked (another size or pixel format).
    #[error(
        "{path}: asked for {width}×{height} YUYV or RGB3, the driver offers {got_width}×{got_height} {got_fourcc}"
    )]
    Unsupported {
        path: PathBuf,
        width: u32,
        height: u32,
        got_width: u32,
        got_height: u32,
        got_fourcc: String,
    },
    #[error("{path}: starting the stream: {source}")]
    Stream { path: PathBuf, source: io::Error },
    #[error("{path}: reading a frame: {source}")]
    Read { path: PathBuf, source: io::Error },
    #[error("{width}×{height} does not fit a camera frame on the bus ({max} bytes of RGB8)")]
    TooLarge { width: u32, height: u32, max: usize },
}

/// Counts of what the stream delivered.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct CaptureCounts {
    /// Good frames dequeued (converted or skipped by the caller's rate).
    pub frames: u64,
    /// Frames the driver flagged as corrupt (`V4L2_BUF_FLAG_ERROR`) or that came short: dropped, never published.
    pub bad: u64,
}

fn fourcc(p: PixelFormat) -> String {
    String::from_utf8_lossy(&p.as_fourcc()).into_owned()
}

/// A V4L2 colour stream, negotiated and streaming.
pub struct V4l2Camera {
    path: PathBuf,
    layout: Layout,
    stream: linuxvideo::stream::ReadStream,
    counts: CaptureCounts,
}

impl V4l2Camera {
    /// Opens `path`, asks for `width`×`height` YUYV (or packed RGB if the device has no YUYV) and starts mmap
    /// streaming. Refuses, naming the device, a file that is not a V4L2 capture device and a driver that answers
    /// with another size or format than asked (the perception process's intrinsics are for the asked size).
    pub fn open(path: &Path, width: u32, height: u32) -> Result<Self, CameraError> {
        let p = || path.to_path_buf();
        if width as usize * height as usize * 3 > CAMERA_MAX_BYTES || width == 0 || height == 0 {
            return Err(CameraError::TooLarge {
                width,
                height,
                max: CAMERA_MAX_BYTES,
            });
        }
        // Opened first by hand: `Device::open` folds "no such file" and "not V4L2" into one io::Error.
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(|source| CameraError::Open { path: p(), source })?;
        let device =
            Device::open(path).map_err(|source| CameraError::NotV4l2 { path: p(), source })?;
        let caps = device
            .capabilities()
            .map_err(|source| CameraError::NotV4l2 { path: p(), source })?;
        let dc = caps.device_capabilities();
        if !dc.contains(CapabilityFlags::VIDEO_CAPTURE) || !dc.contains(CapabilityFlags::STREAMING)
        {
            return Err(CameraError::NotCapture {
                path: p(),
                card: caps.card().to_string(),
                driver: caps.driver().to_string(),
                caps: format!("{dc:?}"),
            });
        }
        // YUYV when the device lists it (the D435's colour node), else packed RGB.
        let has_yuyv = device
            .formats(BufType::VIDEO_CAPTURE)
            .filter_map(Result::ok)
            .any(|f| f.pixel_format() == PixelFormat::YUYV);
        let want = if has_yuyv {
            PixelFormat::YUYV
        } else {
            PixelFormat::RGB3
        };
        let capture = device
            .video_capture(PixFormat::new(width, height, want))
            .map_err(|source| CameraError::Negotiate {
                path: p(),
                width,
                height,
                fourcc: fourcc(want),
                source,
            })?;
        let got = capture.format();
        let layout = Layout::of(
            got.pixel_format().as_fourcc(),
            got.width(),
            got.height(),
            got.bytes_per_line(),
        )
        .filter(|l| l.width == width && l.height == height)
        .ok_or_else(|| CameraError::Unsupported {
            path: p(),
            width,
            height,
            got_width: got.width(),
            got_height: got.height(),
            got_fourcc: fourcc(got.pixel_format()),
        })?;
        let stream = capture
            .into_stream()
            .map_err(|source| CameraError::Stream { path: p(), source })?;
        Ok(Self {
            path: p(),
            layout,
            stream,
            counts: CaptureCounts::default(),
        })
    }

    /// The negotiated layout of the device's frames.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    pub fn counts(&self) -> CaptureCounts {
        self.counts
    }

    /// The stream's file descriptor (to wait for a frame with a timeout before [`V4l2Camera::next`]).
    pub fn stream_fd(&self) -> std::os::fd::BorrowedFd<'_> {
        use std::os::fd::AsFd;
        self.stream.as_fd()
    }

    /// Waits for the next frame and, with `out`, converts it there (a head-camera frame; the header is the
    /// caller's). Returns whether the frame was good: one the driver flagged as corrupt or that came short is
    /// counted and leaves `out` as it was. Every frame is dequeued and given back to the driver at once.
    pub fn next(&mut self, out: Option<&mut CameraFrame>) -> Result<bool, CameraError> {
        let layout = self.layout;
        let ok = self
            .stream
            .dequeue(|buf| {
                if buf.is_error() || buf.len() < layout.frame_bytes() {
                    return Ok(false);
                }
                Ok(match out {
                    // The length was checked above; the size against the frame at open.
                    Some(f) => {
                        let ok = convert::to_frame(&layout, &buf, f);
                        if ok {
                            f.camera = camera_id::HEAD;
                        }
                        ok
                    }
                    None => true,
                })
            })
            .map_err(|source| CameraError::Read {
                path: self.path.clone(),
                source,
            })?;
        if ok {
            self.counts.frames += 1;
        } else {
            self.counts.bad += 1;
        }
        Ok(ok)
    }
}
