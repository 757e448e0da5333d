//! Depth images of the in-hand D435, carried inline at its best mode (848 x 480).

use core::mem::MaybeUninit;

use iceoryx2::prelude::{PlacementDefault, ZeroCopySend};

use crate::placement::placement_from_default;
use crate::pose::Pose;

/// Widest image a [`DepthFrame`] carries, pixels.
pub const DEPTH_MAX_WIDTH: usize = 848;
/// Tallest image a [`DepthFrame`] carries, pixels.
pub const DEPTH_MAX_HEIGHT: usize = 480;
/// Pixel capacity of a [`DepthFrame`].
pub const DEPTH_MAX_PIXELS: usize = DEPTH_MAX_WIDTH * DEPTH_MAX_HEIGHT;

/// Pinhole intrinsics of the depth image, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct CameraIntrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// A frame size that does not fit the inline buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "depth frame size {width} x {height} exceeds the capacity {DEPTH_MAX_WIDTH} x {DEPTH_MAX_HEIGHT} (or is zero)"
)]
pub struct FrameSizeError {
    pub width: u32,
    pub height: u32,
}

/// One depth image with everything needed to back-project it.
///
/// Pixels are row-major with a stride of `width`, so a smaller mode uses the first
/// `width * height` entries of `data`. A raw value of 0 means "no depth".
/// Build it in place: [`DepthFrame::init_in_place`], [`crate::placement::boxed_default`] or a
/// loaned sample; never by value (it is about 800 KB).
#[derive(Clone, PartialEq, ZeroCopySend, PlacementDefault)]
#[repr(C)]
pub struct DepthFrame {
    /// CLOCK_MONOTONIC time of the exposure, ns.
    pub time_ns: u64,
    pub sequence: u64,
    pub intrinsics: CameraIntrinsics,
    /// Metres per raw depth unit (the D435 default is 0.001).
    pub depth_unit_m: f64,
    /// Camera (optical frame) in the robot base frame at capture time.
    pub camera_pose: Pose,
    width: u32,
    height: u32,
    data: [u16; DEPTH_MAX_PIXELS],
}

impl DepthFrame {
    /// Writes an empty frame (size 0 x 0, all pixels 0, identity pose) into `slot` without
    /// building it on the stack, and returns it initialised.
    pub fn init_in_place(slot: &mut MaybeUninit<DepthFrame>) -> &mut DepthFrame {
        // SAFETY: `slot` is valid and aligned for a `DepthFrame`; `placement_default`
        // initialises every field, so `assume_init_mut` is sound afterwards.
        unsafe {
            DepthFrame::placement_default(slot.as_mut_ptr());
            slot.assume_init_mut()
        }
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Sets the image size; the pixels keep their bytes (the caller overwrites them).
    pub fn set_size(&mut self, width: u32, height: u32) -> Result<(), FrameSizeError> {
        if width == 0
            || height == 0
            || width as usize > DEPTH_MAX_WIDTH
            || height as usize > DEPTH_MAX_HEIGHT
        {
            return Err(FrameSizeError { width, height });
        }
        self.width = width;
        self.height = height;
        Ok(())
    }

    /// Number of pixels in use, clamped to the capacity (a peer could write a bad size).
    pub fn pixel_count(&self) -> usize {
        (self.width as usize)
            .saturating_mul(self.height as usize)
            .min(DEPTH_MAX_PIXELS)
    }

    /// The used pixels, row-major.
    pub fn pixels(&self) -> &[u16] {
        &self.data[..self.pixel_count()]
    }

    pub fn pixels_mut(&mut self) -> &mut [u16] {
        let n = self.pixel_count();
        &mut self.data[..n]
    }

    /// Raw value at column `u`, row `v`, or `None` outside the image.
    pub fn raw(&self, u: u32, v: u32) -> Option<u16> {
        (u < self.width && v < self.height)
            .then(|| {
                self.pixels()
                    .get(v as usize * self.width as usize + u as usize)
                    .copied()
            })
            .flatten()
    }

    /// Depth at (u, v) in m, or `None` outside the image or where the camera saw nothing.
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f64> {
        self.raw(u, v)
            .filter(|&d| d != 0)
            .map(|d| d as f64 * self.depth_unit_m)
    }

    /// Camera-frame point (x right, y down, z forward) seen at pixel (u, v), m.
    pub fn back_project(&self, u: u32, v: u32) -> Option<[f64; 3]> {
        let z = self.depth_m(u, v)?;
        let k = &self.intrinsics;
        Some([
            (u as f64 - k.cx) * z / k.fx,
            (v as f64 - k.cy) * z / k.fy,
            z,
        ])
    }
}

impl core::fmt::Debug for DepthFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("DepthFrame")
            .field("time_ns", &self.time_ns)
            .field("sequence", &self.sequence)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("intrinsics", &self.intrinsics)
            .field("depth_unit_m", &self.depth_unit_m)
            .field("camera_pose", &self.camera_pose)
            .finish_non_exhaustive()
    }
}

placement_from_default!(CameraIntrinsics);

impl crate::layout::RawPayload for DepthFrame {
    fn check_enums(_: &[u8]) -> Result<(), crate::layout::LayoutError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::placement::boxed_default;

    #[test]
    fn smaller_mode_uses_a_packed_prefix_and_back_projects() {
        let mut frame = boxed_default::<DepthFrame>();
        assert_eq!(frame.pixels().len(), 0);
        frame.set_size(424, 240).unwrap();
        frame.intrinsics = CameraIntrinsics {
            fx: 300.0,
            fy: 300.0,
            cx: 212.0,
            cy: 120.0,
        };
        frame.depth_unit_m = 0.001;
        frame.pixels_mut()[10 * 424 + 312] = 500;
        assert_eq!(frame.raw(312, 10), Some(500));
        let p = frame.back_project(312, 10).unwrap();
        assert!((p[0] - 100.0 * 0.5 / 300.0).abs() < 1e-12);
        assert!((p[1] + 110.0 * 0.5 / 300.0).abs() < 1e-12);
        assert_eq!(p[2], 0.5);
        assert_eq!(frame.depth_m(0, 0), None);
        assert_eq!(frame.raw(424, 0), None);
    }

    #[test]
    fn oversize_or_empty_frames_are_refused() {
        let mut slot = Box::<DepthFrame>::new_uninit();
        let frame = DepthFrame::init_in_place(&mut slot);
        assert_eq!(
            frame.set_size(849, 480),
            Err(FrameSizeError {
                width: 849,
                height: 480
            })
        );
        assert!(frame.set_size(0, 10).is_err());
        assert!(frame.set_size(848, 480).is_ok());
        assert_eq!(frame.pixels().len(), DEPTH_MAX_PIXELS);
        assert_eq!(frame.camera_pose, Pose::IDENTITY);
    }
}
