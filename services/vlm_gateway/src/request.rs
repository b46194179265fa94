//! What the executive asks: instruction, planner context, optional camera image; and how the
//! image and the user message are encoded. The planner context is the vocabulary's
//! ([`ipc_schemas::PlannerContext`]): the model reads the JSON the executive wrote.

use base64::Engine as _;
pub use ipc_schemas::{GoalErrors, PlannerContext, Pose2};
use thiserror::Error;

use crate::config::ImageCompression;

/// A packed 8-bit RGB image, row-major, `width * height * 3` bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

/// One planning step's question.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerRequest {
    pub instruction: String,
    pub context: PlannerContext,
    pub image: Option<RgbImage>,
}

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum ImageError {
    #[error("image has zero width or height")]
    Empty,
    #[error("image of {width}x{height} needs {expected} bytes, has {actual}")]
    DataLength {
        width: u32,
        height: u32,
        expected: usize,
        actual: usize,
    },
    #[error("PNG encoding failed: {0}")]
    Encode(String),
}

/// Encodes an RGB image as PNG.
pub fn encode_png(image: &RgbImage, compression: ImageCompression) -> Result<Vec<u8>, ImageError> {
    if image.width == 0 || image.height == 0 {
        return Err(ImageError::Empty);
    }
    let expected = (image.width as usize)
        .checked_mul(image.height as usize)
        .and_then(|n| n.checked_mul(3))
        .ok_or(ImageError::DataLength {
            width: image.width,
            height: image.height,
            expected: usize::MAX,
            actual: image.data.len(),
        })?;
    if image.data.len() != expected {
        return Err(ImageError::DataLength {
            width: image.width,
            height: image.height,
            expected,
            actual: image.data.len(),
        });
    }
    let mut out = Vec::with_capacity(expected / 2 + 1024);
    let mut enc = png::Encoder::new(&mut out, image.width, image.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(match compression {
        ImageCompression::None => png::Compression::NoCompression,
        ImageCompression::Fastest => png::Compression::Fastest,
        ImageCompression::Fast => png::Compression::Fast,
        ImageCompression::Balanced => png::Compression::Balanced,
    });
    let mut writer = enc
        .write_header()
        .map_err(|e| ImageError::Encode(e.to_string()))?;
    writer
        .write_image_data(&image.data)
        .map_err(|e| ImageError::Encode(e.to_string()))?;
    writer
        .finish()
        .map_err(|e| ImageError::Encode(e.to_string()))?;
    Ok(out)
}

/// Standard base64 (with padding), as both Ollama `images` and data URIs expect.
pub fn base64_encode(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// Section headers of the user message; the test server parses the context back with them.
pub const INSTRUCTION_HEADER: &str = "INSTRUCTION:\n";
pub const CONTEXT_HEADER: &str = "\n\nPLANNER CONTEXT (JSON):\n";
pub const IMAGE_HEADER: &str = "\n\nIMAGE: ";

/// The user message text: instruction, context as JSON, and a note on the image.
pub fn user_text(request: &PlannerRequest) -> String {
    // PlannerContext holds only finite-or-not floats, strings, bools: serialising cannot fail
    // except for NaN/inf, which serde_json writes as null — acceptable for the model.
    let context = serde_json::to_string(&request.context).unwrap_or_else(|_| "null".to_string());
    let image = match &request.image {
        Some(img) => format!(
            "one third-person RGB view of the scene is attached ({}x{} pixels).",
            img.width, img.height
        ),
        None => "none at this step.".to_string(),
    };
    let mut s = String::with_capacity(request.instruction.len() + context.len() + 160);
    s.push_str(INSTRUCTION_HEADER);
    s.push_str(request.instruction.trim());
    s.push_str(CONTEXT_HEADER);
    s.push_str(&context);
    s.push_str(IMAGE_HEADER);
    s.push_str(&image);
    s
}

/// Reads the planner context back out of a user message made by [`user_text`].
pub fn parse_user_context(text: &str) -> Option<PlannerContext> {
    let start = text.find(CONTEXT_HEADER)? + CONTEXT_HEADER.len();
    let mut stream =
        serde_json::Deserializer::from_str(&text[start..]).into_iter::<PlannerContext>();
    stream.next()?.ok()
}

/// Reads the instruction back out of a user message made by [`user_text`].
pub fn parse_user_instruction(text: &str) -> Option<&str> {
    let rest = text.strip_prefix(INSTRUCTION_HEADER)?;
    Some(&rest[..rest.find(CONTEXT_HEADER)?])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> RgbImage {
        let mut data = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                data.extend_from_slice(&[(x % 256) as u8, (y % 256) as u8, ((x + y) % 256) as u8]);
            }
        }
        RgbImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn an_encoded_image_decodes_to_the_same_pixels_at_every_compression() {
        let img = gradient(37, 21);
        for c in [
            ImageCompression::None,
            ImageCompression::Fastest,
            ImageCompression::Fast,
            ImageCompression::Balanced,
        ] {
            let bytes = encode_png(&img, c).unwrap();
            let mut reader = png::Decoder::new(std::io::Cursor::new(&bytes))
                .read_info()
                .unwrap();
            let mut buf = vec![0; reader.output_buffer_size().unwrap()];
            let info = reader.next_frame(&mut buf).unwrap();
            assert_eq!(
                (info.width, info.height, info.color_type),
                (37, 21, png::ColorType::Rgb)
            );
            assert_eq!(&buf[..info.buffer_size()], &img.data[..], "{c:?}");
        }
    }

    #[test]
    fn images_with_the_wrong_byte_count_or_no_pixels_are_rejected() {
        let mut img = gradient(4, 4);
        img.data.pop();
        assert_eq!(
            encode_png(&img, ImageCompression::Fast),
            Err(ImageError::DataLength {
                width: 4,
                height: 4,
                expected: 48,
                actual: 47
            })
        );
        let empty = RgbImage {
            width: 0,
            height: 4,
            data: vec![],
        };
        assert_eq!(
            encode_png(&empty, ImageCompression::Fast),
            Err(ImageError::Empty)
        );
    }

    #[test]
    fn base64_uses_the_standard_padded_alphabet() {
        assert_eq!(base64_encode(b"\xfb\xff"), "+/8=");
        assert_eq!(base64_encode(b""), "");
    }

    #[test]
    fn the_user_message_carries_instruction_context_and_image_note_and_parses_back() {
        let ctx = PlannerContext {
            previous_keyframe: Some("walk_to_box".into()),
            previous_finished: true,
            previous_succeeded: false,
            robot_root: Pose2::new(1.0, 2.0, 0.0),
            robot_root_z: 0.78,
            object: Some([2.0, 1.0, 0.2, 0.0]),
            goal_errors: Some(GoalErrors {
                root_m: 0.4,
                joint_rmse_rad: 0.1,
                object_m: None,
            }),
            ..Default::default()
        };
        let req = PlannerRequest {
            instruction: "  Pick up the box and put it on the table.\n".into(),
            context: ctx.clone(),
            image: Some(gradient(2, 2)),
        };
        let text = user_text(&req);
        assert!(text.starts_with(
            "INSTRUCTION:\nPick up the box and put it on the table.\n\nPLANNER CONTEXT (JSON):\n{"
        ));
        assert!(text.ends_with("attached (2x2 pixels)."));
        assert_eq!(parse_user_context(&text), Some(ctx));
        assert_eq!(
            parse_user_instruction(&text),
            Some("Pick up the box and put it on the table.")
        );
        let no_image = user_text(&PlannerRequest { image: None, ..req });
        assert!(no_image.ends_with("IMAGE: none at this step."));
    }
}
