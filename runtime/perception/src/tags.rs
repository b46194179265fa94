//! Tag images: the tag36h11 family's codes rendered by the reference library (`apriltag_to_image`), scaled up and
//! written as PNG — what the project prints on the box and what the MuJoCo scene shows.

use std::path::Path;

use crate::PerceptionError;

/// Cells across a tag36h11 image as the library renders it: the 8-cell tag (6×6 data bits inside a black border
/// ring) and a one-cell white ring around it.
pub const TOTAL_CELLS: usize = 10;
/// Cells across the black border's outer edge: the tag's printed size refers to this square.
pub const BORDER_CELLS: usize = 8;

/// A tag image, one byte per cell (0 black, 255 white), `TOTAL_CELLS` × `TOTAL_CELLS`, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagImage {
    pub id: u32,
    pub cells: Vec<u8>,
}

/// The number of tags in tag36h11.
pub fn family_size() -> u32 {
    with_family(|f| {
        // SAFETY: `f` is a live family from tag36h11_create (see with_family); ncodes is a plain field.
        unsafe { (*f).ncodes }
    })
}

fn with_family<T>(body: impl FnOnce(*mut apriltag_sys::apriltag_family_t) -> T) -> T {
    // SAFETY: tag36h11_create returns a heap family (static code tables) that tag36h11_destroy frees; it is used
    // only inside `body` on this thread.
    let f = unsafe { apriltag_sys::tag36h11_create() };
    let out = body(f);
    // SAFETY: `f` came from tag36h11_create and is destroyed once.
    unsafe { apriltag_sys::tag36h11_destroy(f) };
    out
}

/// Tag `id` of tag36h11.
pub fn tag36h11(id: u32) -> Result<TagImage, PerceptionError> {
    let count = family_size();
    if id >= count {
        return Err(PerceptionError::NoSuchTag { id, count });
    }
    with_family(|f| {
        // SAFETY: `f` is live and `id` < ncodes; the library allocates an image_u8 we read and then destroy.
        let im = unsafe { apriltag_sys::apriltag_to_image(f, id as i32) };
        // SAFETY: `im` is a valid image_u8 from the library (width × height bytes per row at `stride`).
        let (w, h, stride, buf) = unsafe { ((*im).width, (*im).height, (*im).stride, (*im).buf) };
        let (w, h, stride) = (w as usize, h as usize, stride as usize);
        let mut cells = vec![0u8; w * h];
        for y in 0..h {
            // SAFETY: row y of the image lies in buf[y·stride .. y·stride + w].
            let row = unsafe { std::slice::from_raw_parts(buf.add(y * stride), w) };
            cells[y * w..(y + 1) * w].copy_from_slice(row);
        }
        // SAFETY: `im` came from apriltag_to_image and is destroyed once; `cells` holds a copy.
        unsafe { apriltag_sys::image_u8_destroy(im) };
        if w != TOTAL_CELLS || h != TOTAL_CELLS {
            return Err(PerceptionError::Image {
                width: w,
                height: h,
                detail: format!("tag36h11 renders {TOTAL_CELLS}x{TOTAL_CELLS} cells"),
            });
        }
        Ok(TagImage { id, cells })
    })
}

impl TagImage {
    /// The image at `px` pixels per cell (grey, rows top to bottom).
    pub fn scaled(&self, px: usize) -> (usize, Vec<u8>) {
        let n = TOTAL_CELLS * px;
        let mut out = vec![0u8; n * n];
        for (i, o) in out.iter_mut().enumerate() {
            let (x, y) = (i % n / px, i / n / px);
            *o = self.cells[y * TOTAL_CELLS + x];
        }
        (n, out)
    }

    /// Writes the image at `px` pixels per cell as an 8-bit RGB PNG (MuJoCo's texture loader reads RGB PNGs).
    pub fn write_png(&self, px: usize, path: &Path) -> Result<(), PerceptionError> {
        let err = |detail: String| PerceptionError::Write {
            path: path.display().to_string(),
            detail,
        };
        let (n, grey) = self.scaled(px);
        let rgb: Vec<u8> = grey.iter().flat_map(|&v| [v, v, v]).collect();
        let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), n as u32, n as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
        w.write_image_data(&rgb).map_err(|e| err(e.to_string()))?;
        w.finish().map_err(|e| err(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tag_has_a_white_ring_a_black_border_and_differs_from_the_next_tag() {
        assert_eq!(family_size(), 587);
        let t = tag36h11(0).unwrap();
        let at = |x: usize, y: usize| t.cells[y * TOTAL_CELLS + x];
        for i in 0..TOTAL_CELLS {
            assert_eq!(
                (at(i, 0), at(0, i), at(i, 9), at(9, i)),
                (255, 255, 255, 255)
            );
        }
        for i in 1..9 {
            assert_eq!((at(i, 1), at(1, i), at(i, 8), at(8, i)), (0, 0, 0, 0));
        }
        assert_ne!(t.cells, tag36h11(1).unwrap().cells);
        assert!(matches!(
            tag36h11(587),
            Err(PerceptionError::NoSuchTag {
                id: 587,
                count: 587
            })
        ));
    }
}
