//! Camera frames as Foxglove's `foxglove.RawImage`, JSON-encoded.

use base64::Engine as _;
use poke_contract::messages::{FrameHeader, PixelFormat, Stamp};
use serde_json::{json, Value};

/// The schema name Foxglove's image panel knows.
pub const SCHEMA_NAME: &str = "foxglove.RawImage";

/// The `frame_id` written for the camera.
pub const FRAME_ID: &str = "camera";

/// The JSON Schema of `foxglove.RawImage` (as Foxglove publishes it).
pub fn json_schema() -> Value {
    json!({
        "title": SCHEMA_NAME,
        "description": "A raw image",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "title": "time",
                "properties": {
                    "sec": {"type": "integer", "minimum": 0},
                    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
                },
                "description": "Timestamp of image"
            },
            "frame_id": {"type": "string", "description": "Frame of reference for the image. The origin of the frame is the optical center of the camera. +x points to the right in the image, +y points down, and +z points into the plane of the image."},
            "width": {"type": "integer", "minimum": 0, "description": "Image width"},
            "height": {"type": "integer", "minimum": 0, "description": "Image height"},
            "encoding": {"type": "string", "description": "Encoding of the raw image data"},
            "step": {"type": "integer", "minimum": 0, "description": "Byte length of a single row"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "Raw image data"}
        }
    })
}

/// Why a recorded image cannot be turned back into a camera frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageDecodeError {
    /// A field is missing or of the wrong JSON type.
    #[error("foxglove.RawImage field {0:?} is missing or of the wrong type")]
    Field(&'static str),
    /// The encoding is not one the camera topic carries.
    #[error("foxglove.RawImage encoding {0:?}: only \"rgb8\" is allowed")]
    Encoding(String),
    /// `data` is not base64.
    #[error("foxglove.RawImage data is not base64: {0}")]
    Base64(String),
    /// `data` holds fewer bytes than `step` × `height`.
    #[error("foxglove.RawImage data holds {len} bytes, step x height = {needed}")]
    Length {
        /// Bytes decoded.
        len: usize,
        /// Bytes the header needs.
        needed: usize,
    },
}

/// The JSON message of a frame. Only RGB8 is in the contract; another
/// format code is written with encoding `unknown`.
pub fn to_json(header: &FrameHeader, pixels: &[u8]) -> Vec<u8> {
    let encoding = match PixelFormat::from_code(header.format) {
        Some(PixelFormat::Rgb8) => "rgb8",
        None => "unknown",
    };
    let data = base64::engine::general_purpose::STANDARD.encode(pixels);
    let value = json!({
        "timestamp": {"sec": header.stamp.t_ns / 1_000_000_000, "nsec": header.stamp.t_ns % 1_000_000_000},
        "frame_id": FRAME_ID,
        "width": header.width,
        "height": header.height,
        "encoding": encoding,
        "step": header.stride,
        "data": data,
    });
    serde_json::to_vec(&value).unwrap_or_default()
}

/// The camera frame of a JSON `foxglove.RawImage`; `seq` becomes the
/// header's sequence number (the recorder keeps it in the MCAP message's
/// `sequence`).
pub fn from_json(value: &Value, seq: u64) -> Result<(FrameHeader, Vec<u8>), ImageDecodeError> {
    let u = |v: &Value, name: &'static str| v.get(name).and_then(Value::as_u64).ok_or(ImageDecodeError::Field(name));
    let ts = value.get("timestamp").ok_or(ImageDecodeError::Field("timestamp"))?;
    let t_ns = u(ts, "sec")? * 1_000_000_000 + u(ts, "nsec")?;
    let encoding = value.get("encoding").and_then(Value::as_str).ok_or(ImageDecodeError::Field("encoding"))?;
    if encoding != "rgb8" {
        return Err(ImageDecodeError::Encoding(encoding.into()));
    }
    let to_u32 = |x: u64, name| u32::try_from(x).map_err(|_| ImageDecodeError::Field(name));
    let header = FrameHeader {
        stamp: Stamp { t_ns, seq },
        width: to_u32(u(value, "width")?, "width")?,
        height: to_u32(u(value, "height")?, "height")?,
        stride: to_u32(u(value, "step")?, "step")?,
        format: PixelFormat::Rgb8.code(),
    };
    let data = value.get("data").and_then(Value::as_str).ok_or(ImageDecodeError::Field("data"))?;
    let pixels =
        base64::engine::general_purpose::STANDARD.decode(data).map_err(|e| ImageDecodeError::Base64(e.to_string()))?;
    let needed = header.stride as usize * header.height as usize;
    if pixels.len() < needed {
        return Err(ImageDecodeError::Length { len: pixels.len(), needed });
    }
    Ok((header, pixels))
}
