//! A capture buffer → the bus's RGB8 frame: YUYV 4:2:2 (BT.601, limited range: the colorimetry V4L2 gives
//! standard-definition YUYV, and what `uvcvideo` reports for the D435's colour node) or packed RGB, each row of
//! the buffer `stride` bytes long (drivers may pad rows). No allocation: it runs once per frame.

use ipc_schemas::CameraFrame;

/// The pixel formats the camera process reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pixels {
    /// `YUYV`: Y0 U Y1 V for each pair of pixels.
    Yuyv,
    /// `RGB3`: R G B per pixel.
    Rgb3,
}

/// How a capture buffer is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    pub pixels: Pixels,
    pub width: u32,
    pub height: u32,
    /// Bytes from one row to the next (at least the row's pixels).
    pub stride: u32,
}

impl Layout {
    /// The layout of a negotiated format: `None` for another fourcc, an odd YUYV width or a stride shorter than a
    /// row.
    pub fn of(fourcc: [u8; 4], width: u32, height: u32, stride: u32) -> Option<Self> {
        let (pixels, bpp) = match &fourcc {
            b"YUYV" if width.is_multiple_of(2) => (Pixels::Yuyv, 2),
            b"RGB3" => (Pixels::Rgb3, 3),
            _ => return None,
        };
        let row = width.checked_mul(bpp)?;
        // A driver that leaves bytesperline 0 packs rows tightly.
        let stride = if stride == 0 { row } else { stride };
        (stride >= row && width > 0 && height > 0).then_some(Self {
            pixels,
            width,
            height,
            stride,
        })
    }

    fn row_bytes(&self) -> usize {
        self.width as usize
            * match self.pixels {
                Pixels::Yuyv => 2,
                Pixels::Rgb3 => 3,
            }
    }

    /// Bytes a whole frame needs in the buffer (the last row need not be padded).
    pub fn frame_bytes(&self) -> usize {
        self.stride as usize * (self.height as usize - 1) + self.row_bytes()
    }
}

/// One BT.601 limited-range Y'CbCr sample → R'G'B', in 8-bit fixed point (coefficients × 256, rounded: 1.164 →
/// 298, 1.596 → 409, 0.392 → 100, 0.813 → 208, 2.017 → 516).
#[inline]
pub fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    let c = 298 * (i32::from(y) - 16);
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    let px = |x: i32| ((x + 128) >> 8).clamp(0, 255) as u8;
    [px(c + 409 * e), px(c - 100 * d - 208 * e), px(c + 516 * d)]
}

/// Converts the buffer `src` laid out as `layout` into `out` (width, height and pixels set). Returns false,
/// leaving `out` as it was, when `src` is shorter than a frame or the frame does not fit `out`.
pub fn to_frame(layout: &Layout, src: &[u8], out: &mut CameraFrame) -> bool {
    let (w, h) = (layout.width as usize, layout.height as usize);
    if src.len() < layout.frame_bytes() || w * h * 3 > out.data.len() {
        return false;
    }
    let stride = layout.stride as usize;
    for (r, dst) in out.data[..w * h * 3].chunks_exact_mut(w * 3).enumerate() {
        let row = &src[r * stride..r * stride + layout.row_bytes()];
        match layout.pixels {
            Pixels::Rgb3 => dst.copy_from_slice(row),
            Pixels::Yuyv => {
                for (quad, pair) in row.chunks_exact(4).zip(dst.chunks_exact_mut(6)) {
                    let (y0, u, y1, v) = (quad[0], quad[1], quad[2], quad[3]);
                    pair[..3].copy_from_slice(&yuv_to_rgb(y0, u, v));
                    pair[3..].copy_from_slice(&yuv_to_rgb(y1, u, v));
                }
            }
        }
    }
    out.width = layout.width;
    out.height = layout.height;
    true
}
