//! The RealSense backend: a D400 camera (the D435 in the hand) over realsense-rust, behind
//! orl-drivers' [`DepthCameraDriver`]. Cargo feature `device`; linking needs librealsense2
//! (`pkg-config realsense2`). `--features docs-only` compiles it without the library
//! (realsense-sys `docs-only`), which is what CI does where it is missing.
//!
//! Mapped: the depth stream at 848 x 480 Z16 (the D435's best depth mode, REFERENCE.md) and
//! 30 or 90 fps; the intrinsics of that stream and the depth unit of the depth sensor, read
//! from the device when it opens; each frame's pixels (row by row, since the device's
//! stride may pad rows), its frame number as the sequence, and its capture time. The D435's
//! depth stream is rectified (its distortion coefficients are zero), so fx, fy, cx, cy
//! describe it fully. The camera pose at capture is the caller's (orl-camera, from the arm).
//!
//! Time: librealsense stamps frames in the host's system (wall) clock when the device's
//! global time is on (`GlobalTime` / `SystemTime` domains); that is moved to CLOCK_MONOTONIC
//! by the offset between the two clocks when the frame is taken. A frame stamped in the
//! camera's own clock (`HardwareClock`) gets the CLOCK_MONOTONIC time it arrived.

#![cfg(feature = "device")]

use std::collections::HashSet;
use std::ffi::CString;
use std::time::Duration;

use orl_messages::clock::monotonic_ns;
use orl_messages::{CameraIntrinsics, DepthFrame};
use realsense_rust::config::Config;
use realsense_rust::context::Context;
use realsense_rust::frame::{DepthFrame as RsDepthFrame, FrameEx};
use realsense_rust::kind::{
    Rs2CameraInfo, Rs2Extension, Rs2Format, Rs2Option, Rs2ProductLine, Rs2StreamKind,
    Rs2TimestampDomain,
};
use realsense_rust::pipeline::{ActivePipeline, InactivePipeline};

use orl_drivers::camera::{copy_z16, wall_stamp_to_monotonic_ns};
use orl_drivers::{CameraError, DepthCameraDriver};

/// Depth mode: the D435's best (REFERENCE.md section 4).
pub const DEPTH_WIDTH: u32 = 848;
pub const DEPTH_HEIGHT: u32 = 480;
/// Frame rates the D435 offers at 848 x 480 that orl uses.
pub const FRAME_RATES: [u32; 2] = [30, 90];

/// Which camera, and how fast.
#[derive(Debug, Clone, PartialEq)]
pub struct RealSenseConfig {
    /// Serial number of the camera; `None` takes the first D400 found.
    pub serial: Option<String>,
    /// 30 or 90.
    pub fps: u32,
    /// Longest wait for one frame.
    pub frame_timeout: Duration,
}

impl Default for RealSenseConfig {
    fn default() -> Self {
        Self {
            serial: None,
            fps: 30,
            frame_timeout: Duration::from_millis(1000),
        }
    }
}

fn backend(what: &str, e: impl std::fmt::Display) -> CameraError {
    CameraError::Backend(format!("realsense {what}: {e}"))
}

/// A D400 depth camera streaming 848 x 480 Z16.
pub struct RealSenseCamera {
    pipeline: ActivePipeline,
    serial: String,
    intrinsics: CameraIntrinsics,
    depth_unit_m: f64,
    config: RealSenseConfig,
}

impl std::fmt::Debug for RealSenseCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RealSenseCamera")
            .field("serial", &self.serial)
            .field("intrinsics", &self.intrinsics)
            .field("depth_unit_m", &self.depth_unit_m)
            .field("config", &self.config)
            .finish()
    }
}

impl RealSenseCamera {
    /// Opens the camera, starts the depth stream and reads its intrinsics and depth unit.
    pub fn open(config: &RealSenseConfig) -> Result<Self, CameraError> {
        if !FRAME_RATES.contains(&config.fps) {
            return Err(CameraError::Backend(format!(
                "realsense fps = {} is not one of {FRAME_RATES:?}",
                config.fps
            )));
        }
        let context = Context::new().map_err(|e| backend("context", e))?;
        let devices = context.query_devices(HashSet::from([Rs2ProductLine::D400]));
        let serial_of = |d: &realsense_rust::device::Device| {
            d.info(Rs2CameraInfo::SerialNumber)
                .map(|s| s.to_string_lossy().into_owned())
        };
        let device = match &config.serial {
            Some(want) => devices
                .iter()
                .find(|d| serial_of(d).as_deref() == Some(want.as_str()))
                .ok_or_else(|| {
                    CameraError::Backend(format!("no RealSense D400 with serial {want}"))
                })?,
            None => devices
                .first()
                .ok_or_else(|| CameraError::Backend("no RealSense D400 camera found".into()))?,
        };
        let serial = serial_of(device)
            .ok_or_else(|| CameraError::Backend("the RealSense camera has no serial".into()))?;
        let serial_c = CString::new(serial.clone()).map_err(|e| backend("serial", e))?;

        let mut rs_config = Config::new();
        rs_config
            .enable_device_from_serial(&serial_c)
            .map_err(|e| backend("enable device", e))?
            .disable_all_streams()
            .map_err(|e| backend("disable streams", e))?
            .enable_stream(
                Rs2StreamKind::Depth,
                None,
                DEPTH_WIDTH as usize,
                DEPTH_HEIGHT as usize,
                Rs2Format::Z16,
                config.fps as usize,
            )
            .map_err(|e| backend("enable depth 848x480 Z16", e))?;
        let pipeline = InactivePipeline::try_from(&context).map_err(|e| backend("pipeline", e))?;
        let pipeline = pipeline
            .start(Some(rs_config))
            .map_err(|e| backend(&format!("start depth at {} fps", config.fps), e))?;

        let profile = pipeline.profile();
        let depth = profile
            .streams()
            .iter()
            .find(|s| s.kind() == Rs2StreamKind::Depth)
            .ok_or_else(|| CameraError::Backend("the started pipeline has no depth".into()))?;
        let i = depth
            .intrinsics()
            .map_err(|e| backend("depth intrinsics", e))?;
        if i.width() != DEPTH_WIDTH as usize || i.height() != DEPTH_HEIGHT as usize {
            return Err(CameraError::Backend(format!(
                "realsense depth intrinsics are for {} x {}, not {DEPTH_WIDTH} x {DEPTH_HEIGHT}",
                i.width(),
                i.height()
            )));
        }
        let intrinsics = CameraIntrinsics {
            fx: f64::from(i.fx()),
            fy: f64::from(i.fy()),
            cx: f64::from(i.ppx()),
            cy: f64::from(i.ppy()),
        };
        let depth_unit_m = profile
            .device()
            .sensors()
            .iter()
            .find(|s| s.extension() == Rs2Extension::DepthSensor)
            .and_then(|s| s.get_option(Rs2Option::DepthUnits))
            .map(f64::from)
            .ok_or_else(|| {
                CameraError::Backend("the depth sensor does not report its depth unit".into())
            })?;
        if !(depth_unit_m > 0.0 && depth_unit_m.is_finite()) {
            return Err(CameraError::Backend(format!(
                "realsense depth unit = {depth_unit_m} m is not positive"
            )));
        }
        Ok(Self {
            pipeline,
            serial,
            intrinsics,
            depth_unit_m,
            config: config.clone(),
        })
    }

    /// Serial number of the open camera.
    pub fn serial(&self) -> &str {
        &self.serial
    }
}

/// CLOCK_MONOTONIC of a frame stamped `stamp_ms` in the host's wall clock, or `arrival_ns`
/// for a stamp in the camera's own clock.
fn capture_time_ns(domain: Rs2TimestampDomain, stamp_ms: f64, arrival_ns: u64) -> u64 {
    match domain {
        Rs2TimestampDomain::GlobalTime | Rs2TimestampDomain::SystemTime => {
            wall_stamp_to_monotonic_ns(stamp_ms, arrival_ns)
        }
        _ => arrival_ns,
    }
}

impl DepthCameraDriver for RealSenseCamera {
    fn intrinsics(&self) -> CameraIntrinsics {
        self.intrinsics
    }

    fn resolution(&self) -> (u32, u32) {
        (DEPTH_WIDTH, DEPTH_HEIGHT)
    }

    fn depth_unit_m(&self) -> f64 {
        self.depth_unit_m
    }

    fn next_frame(&mut self, frame: &mut DepthFrame) -> Result<(), CameraError> {
        let timeout = self.config.frame_timeout;
        let frames = self.pipeline.wait(Some(timeout)).map_err(|e| match e {
            realsense_rust::pipeline::FrameWaitError::DidTimeoutBeforeFrameArrival => {
                CameraError::Timeout {
                    timeout_ms: timeout.as_millis() as u64,
                }
            }
            other => backend("wait for a frame", other),
        })?;
        let arrival_ns = monotonic_ns();
        let depth = frames
            .frames_of_type::<RsDepthFrame>()
            .pop()
            .ok_or_else(|| CameraError::Backend("a frame set without depth".into()))?;
        let (width, height) = (depth.width(), depth.height());
        if depth.bits_per_pixel() != 16 {
            return Err(CameraError::Backend(format!(
                "realsense depth has {} bits per pixel, not 16 (Z16)",
                depth.bits_per_pixel()
            )));
        }
        frame
            .set_size(width as u32, height as u32)
            .map_err(|_| CameraError::ModeTooLarge {
                width: width as u32,
                height: height as u32,
            })?;
        // SAFETY: librealsense owns `get_data_size()` bytes at `get_data()` for as long as
        // `depth` lives; they are only read here, as bytes (no alignment is assumed).
        let data = unsafe {
            std::slice::from_raw_parts(
                (depth.get_data() as *const std::os::raw::c_void).cast::<u8>(),
                depth.get_data_size(),
            )
        };
        copy_z16(data, width, height, depth.stride(), frame.pixels_mut())?;
        frame.time_ns = capture_time_ns(depth.timestamp_domain(), depth.timestamp(), arrival_ns);
        frame.sequence = depth.frame_number();
        frame.intrinsics = self.intrinsics;
        frame.depth_unit_m = self.depth_unit_m;
        Ok(())
    }
}
