//! Errors of the simulated depth camera.

use std::path::PathBuf;

/// What can go wrong when configuring the camera or reading/writing its images.
#[derive(Debug, thiserror::Error)]
pub enum DepthCameraError {
    /// An intrinsic parameter is out of range (zero size, non-positive focal length, NaN).
    #[error("invalid intrinsics: field `{field}` = {value} ({reason})")]
    InvalidIntrinsics {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// A noise-model parameter is out of range.
    #[error("invalid D435 noise model: field `{field}` = {value} ({reason})")]
    InvalidNoise {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// The depth unit is non-positive, or too small to encode `max_depth` in 16 bits.
    #[error("invalid depth unit {depth_unit} m/count ({reason})")]
    InvalidDepthUnit { depth_unit: f64, reason: String },
    /// A render shape has a non-positive or non-finite size.
    #[error("invalid render shape (label {label}): field `{field}` = {value} ({reason})")]
    InvalidShape {
        label: u16,
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// Intrinsics passed alongside an image do not describe that image.
    #[error(
        "intrinsics are {intrinsics_width}x{intrinsics_height} but the image is {image_width}x{image_height}"
    )]
    SizeMismatch {
        intrinsics_width: u32,
        intrinsics_height: u32,
        image_width: u32,
        image_height: u32,
    },
    /// Opening or creating an image file failed.
    #[error("cannot access depth image file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("cannot encode PNG {path}: {source}")]
    PngEncode {
        path: PathBuf,
        #[source]
        source: png::EncodingError,
    },
    /// PNG decoding failed.
    #[error("cannot decode PNG {path}: {source}")]
    PngDecode {
        path: PathBuf,
        #[source]
        source: png::DecodingError,
    },
    /// The PNG decoded fine but is not a 16-bit single-channel Z16 image.
    #[error("PNG {path} is not a 16-bit grayscale depth image: {found}")]
    NotZ16 { path: PathBuf, found: String },
}
