//! The depth camera capability: intrinsics, and the next frame written into the caller's
//! buffer (a loaned shared-memory sample, so a frame is never copied on its way out).

use orl_messages::{CameraIntrinsics, DepthFrame};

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

// Frame helpers of the RealSense backend (orl-realsense); here, so they are tested without
// librealsense.

/// Copies Z16 rows of `stride` bytes into `out` (row-major, `width` per row); a frame of
/// another size or bit depth is refused.
pub fn copy_z16(
    data: &[u8],
    width: usize,
    height: usize,
    stride: usize,
    out: &mut [u16],
) -> Result<(), CameraError> {
    if stride < width * 2 || data.len() < stride * height || out.len() < width * height {
        return Err(CameraError::Backend(format!(
            "realsense frame of {} bytes, stride {stride}, does not hold {width} x {height} Z16",
            data.len()
        )));
    }
    for (row, dst) in out.chunks_exact_mut(width).take(height).enumerate() {
        let src = &data[row * stride..row * stride + width * 2];
        for (d, s) in dst.iter_mut().zip(src.chunks_exact(2)) {
            *d = u16::from_le_bytes([s[0], s[1]]);
        }
    }
    Ok(())
}

/// CLOCK_MONOTONIC of a stamp `stamp_ms` in the host's wall clock (ms since the Unix epoch),
/// given the CLOCK_MONOTONIC `arrival_ns` at which the frame was taken: the stamp's age on
/// the wall clock, subtracted from the arrival.
pub fn wall_stamp_to_monotonic_ns(stamp_ms: f64, arrival_ns: u64) -> u64 {
    let wall_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let age_ns = wall_ns.saturating_sub((stamp_ms * 1e6) as u64);
    arrival_ns.saturating_sub(age_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z16_rows_are_copied_without_their_padding() {
        // 3 x 2 pixels, rows padded to 8 bytes.
        let data = [1, 0, 2, 0, 3, 1, 0xAA, 0xBB, 4, 0, 5, 0, 0, 2, 0xCC, 0xDD];
        let mut out = [0u16; 6];
        copy_z16(&data, 3, 2, 8, &mut out).unwrap();
        assert_eq!(out, [1, 2, 0x0103, 4, 5, 0x0200]);
        let err = copy_z16(&data, 4, 2, 8, &mut out).unwrap_err();
        assert!(err.to_string().contains("stride 8"), "{err}");
    }

    #[test]
    fn wall_clock_stamps_move_to_the_monotonic_clock() {
        let wall_ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
            * 1e3;
        let arrival = 10_000_000_000;
        // Exposed 20 ms before now: 20 ms before the arrival.
        let t = wall_stamp_to_monotonic_ns(wall_ms - 20.0, arrival);
        // At least the 20 ms (less rounding), plus however long this thread was held up.
        let age = arrival - t;
        assert!((19_000_000..500_000_000).contains(&age), "{age}");
    }
}
