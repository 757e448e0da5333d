//! Pinhole intrinsics of the depth stream.

use super::error::DepthCameraError;

/// Pinhole intrinsics (librealsense `rs2_intrinsics` without distortion: the D435 depth stream
/// reports none). Pixel `(u, v)` has its centre at image coordinates `(u, v)`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// REFERENCE.md section 4: example D435 depth intrinsics at 1280 x 720.
    pub fn d435_1280x720() -> Self {
        Self {
            width: 1280,
            height: 720,
            fx: 639.0,
            fy: 639.0,
            cx: 635.5,
            cy: 359.2,
        }
    }

    /// The 848 x 480 depth mode (best depth quality on the D435), scaled from the 1280 x 720
    /// example: fx = 423.3, fy = 426.0, cx = 420.9, cy = 239.3.
    pub fn d435_848x480() -> Self {
        Self::d435_1280x720().scaled_to(848, 480)
    }

    /// The same optics resampled to `width x height`. Each axis scales by its own ratio, and
    /// the principal point keeps its place relative to pixel edges (pixel centres sit at
    /// integer coordinates, so `c' = (c + 0.5) * s - 0.5`).
    pub fn scaled_to(&self, width: u32, height: u32) -> Self {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        Self {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    /// Horizontal and vertical field of view in radians (edge to edge).
    pub fn field_of_view(&self) -> (f64, f64) {
        let w = f64::from(self.width);
        let h = f64::from(self.height);
        let horizontal =
            ((self.cx + 0.5) / self.fx).atan() + ((w - 0.5 - self.cx) / self.fx).atan();
        let vertical = ((self.cy + 0.5) / self.fy).atan() + ((h - 0.5 - self.cy) / self.fy).atan();
        (horizontal, vertical)
    }

    /// Checks that the intrinsics describe a real image.
    pub fn validate(&self) -> Result<(), DepthCameraError> {
        let bad = |field, value, reason| {
            Err(DepthCameraError::InvalidIntrinsics {
                field,
                value,
                reason,
            })
        };
        if self.width == 0 {
            return bad("width", 0.0, "must be at least 1 pixel");
        }
        if self.height == 0 {
            return bad("height", 0.0, "must be at least 1 pixel");
        }
        for (field, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0) {
                return bad(field, value, "focal length must be finite and positive");
            }
        }
        for (field, value) in [("cx", self.cx), ("cy", self.cy)] {
            if !value.is_finite() {
                return bad(field, value, "principal point must be finite");
            }
        }
        Ok(())
    }
}
