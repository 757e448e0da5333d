//! The Z16 depth image with its ground-truth labels, and its file and point-cloud forms.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use nalgebra::{Isometry3, Point3};

use super::error::DepthCameraError;
use super::intrinsics::Intrinsics;

/// One depth frame as the D435 streams it (`RS2_FORMAT_Z16`), plus the body label of the
/// first surface along each pixel's ray (ground truth, set even where the depth is dropped).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    /// Metres per count.
    pub depth_unit: f64,
    /// Row-major depth counts; 0 = no return.
    pub data: Vec<u16>,
    /// Row-major body labels; 0 = nothing hit or unlabelled body.
    pub labels: Vec<u16>,
}

impl DepthImage {
    /// An all-"no return" image of the given size.
    pub fn new(width: u32, height: u32, depth_unit: f64) -> Self {
        let n = width as usize * height as usize;
        Self {
            width,
            height,
            depth_unit,
            data: vec![0; n],
            labels: vec![0; n],
        }
    }

    /// Resizes in place, reusing the buffers' capacity; contents are unspecified.
    pub(crate) fn reshape(&mut self, width: u32, height: u32, depth_unit: f64) {
        let n = width as usize * height as usize;
        self.width = width;
        self.height = height;
        self.depth_unit = depth_unit;
        self.data.resize(n, 0);
        self.labels.resize(n, 0);
    }

    fn index(&self, u: u32, v: u32) -> Option<usize> {
        (u < self.width && v < self.height).then(|| v as usize * self.width as usize + u as usize)
    }

    /// Depth of pixel `(u, v)` in metres; `None` off the image or where there is no return.
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f64> {
        let count = self.data[self.index(u, v)?];
        (count != 0).then(|| f64::from(count) * self.depth_unit)
    }

    /// Ground-truth label of pixel `(u, v)`; `None` off the image.
    pub fn label(&self, u: u32, v: u32) -> Option<u16> {
        Some(self.labels[self.index(u, v)?])
    }

    /// Number of pixels with a depth return.
    pub fn valid_pixel_count(&self) -> usize {
        self.data.iter().filter(|&&c| c != 0).count()
    }

    /// Writes the raw Z16 counts as a 16-bit grayscale PNG (the format librealsense tools
    /// and ROS use for depth frames). Labels are not stored.
    pub fn write_png(&self, path: &Path) -> Result<(), DepthCameraError> {
        let bytes: Vec<u8> = self.data.iter().flat_map(|c| c.to_be_bytes()).collect();
        write_grayscale(
            path,
            self.width,
            self.height,
            png::BitDepth::Sixteen,
            &bytes,
        )
    }

    /// Writes an 8-bit preview for people: near = bright, far = dark, no return = black.
    /// Scaled between the nearest and farthest return of this frame.
    pub fn write_preview_png(&self, path: &Path) -> Result<(), DepthCameraError> {
        let valid = self.data.iter().copied().filter(|&c| c != 0);
        let lo = valid.clone().min().unwrap_or(0);
        let hi = valid.max().unwrap_or(0);
        let span = f64::from(hi.saturating_sub(lo)).max(1.0);
        let bytes: Vec<u8> = self
            .data
            .iter()
            .map(|&c| {
                if c == 0 {
                    0
                } else {
                    // 1..=255 so that a return never looks like "no return".
                    (255.0 - 254.0 * f64::from(c - lo) / span).round() as u8
                }
            })
            .collect();
        write_grayscale(path, self.width, self.height, png::BitDepth::Eight, &bytes)
    }

    /// Reads a 16-bit grayscale PNG written by [`DepthImage::write_png`]; labels come back 0.
    pub fn read_png(path: &Path, depth_unit: f64) -> Result<Self, DepthCameraError> {
        let file = File::open(path).map_err(|source| DepthCameraError::Io {
            path: path.to_owned(),
            source,
        })?;
        let decode = |source| DepthCameraError::PngDecode {
            path: path.to_owned(),
            source,
        };
        let mut reader = png::Decoder::new(BufReader::new(file))
            .read_info()
            .map_err(decode)?;
        let (color, depth) = reader.output_color_type();
        if color != png::ColorType::Grayscale || depth != png::BitDepth::Sixteen {
            return Err(DepthCameraError::NotZ16 {
                path: path.to_owned(),
                found: format!("{color:?} at {depth:?}"),
            });
        }
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| DepthCameraError::NotZ16 {
                path: path.to_owned(),
                found: "image too large for memory".to_owned(),
            })?;
        let mut bytes = vec![0; size];
        let info = reader.next_frame(&mut bytes).map_err(decode)?;
        let data: Vec<u16> = bytes[..info.buffer_size()]
            .chunks_exact(2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]))
            .collect();
        let labels = vec![0; data.len()];
        Ok(Self {
            width: info.width,
            height: info.height,
            depth_unit,
            data,
            labels,
        })
    }

    /// Deprojects every return to a world point (librealsense `rs2_deproject_pixel_to_point`
    /// without distortion), using `camera_pose`, the world pose of the optical frame.
    pub fn point_cloud(
        &self,
        intr: &Intrinsics,
        camera_pose: &Isometry3<f64>,
    ) -> Result<Vec<Point3<f64>>, DepthCameraError> {
        if intr.width != self.width || intr.height != self.height {
            return Err(DepthCameraError::SizeMismatch {
                intrinsics_width: intr.width,
                intrinsics_height: intr.height,
                image_width: self.width,
                image_height: self.height,
            });
        }
        intr.validate()?;
        let mut points = Vec::with_capacity(self.valid_pixel_count());
        for (i, &count) in self.data.iter().enumerate() {
            if count == 0 {
                continue;
            }
            let u = (i % self.width as usize) as f64;
            let v = (i / self.width as usize) as f64;
            let z = f64::from(count) * self.depth_unit;
            let p = Point3::new((u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z);
            points.push(camera_pose * p);
        }
        Ok(points)
    }
}

fn write_grayscale(
    path: &Path,
    width: u32,
    height: u32,
    depth: png::BitDepth,
    bytes: &[u8],
) -> Result<(), DepthCameraError> {
    let file = File::create(path).map_err(|source| DepthCameraError::Io {
        path: path.to_owned(),
        source,
    })?;
    let encode = |source| DepthCameraError::PngEncode {
        path: path.to_owned(),
        source,
    };
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(depth);
    let mut writer = encoder.write_header().map_err(encode)?;
    writer.write_image_data(bytes).map_err(encode)?;
    writer.finish().map_err(encode)
}
