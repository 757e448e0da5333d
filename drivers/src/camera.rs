//! The depth camera capability: intrinsics, and the next frame written into the caller's
//! buffer (a loaned shared-memory sample, so a frame is never copied on its way out).

use messages::{CameraIntrinsics, DepthFrame};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("no frame within {timeout_ms} ms")]
    Timeout { timeout_ms: u64 },
    #[error("camera mode {width} x {height} does not fit a DepthFrame")]
    ModeTooLarge { width: u32, height: u32 },
    #[error("camera backend failed: {0}")]
    Backend(String),
}

/// A depth camera.
pub trait DepthCameraDriver {
    /// Intrinsics of the depth stream in its current mode.
    fn intrinsics(&self) -> CameraIntrinsics;
    /// Width and height of the depth stream, pixels.
    fn resolution(&self) -> (u32, u32);
    /// Metres per raw depth unit.
    fn depth_unit_m(&self) -> f64;
    /// Waits for the next frame and writes its pixels, size, intrinsics, depth unit, capture
    /// time and sequence into `frame`. The camera pose is the caller's: it comes from the arm.
    fn next_frame(&mut self, frame: &mut DepthFrame) -> Result<(), CameraError>;
}
