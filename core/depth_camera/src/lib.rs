//! Simulated Intel RealSense D435 depth stream, and EdgePush's labelled top-down view.
//!
//! Renders Z16 depth frames of a scene of analytic primitives by casting one ray per pixel
//! (never by rasterising meshes or calling parry, which is far slower per ray), then applies
//! the D435's range limits and stereo noise. Frames are deterministic in `(scene, pose,
//! seed)`, whatever the thread count. This crate depends on geometry and randomness only:
//! never on the physics world, so perception can be tested against it alone, and the
//! planner can render the view a skill's Θ reads from the scene it estimates
//! ([`top_down`]) without linking the simulator.
//!
//! How a frame is made:
//! - Pixel `(u, v)` casts the ray `((u - cx) / fx, (v - cy) / fy, 1)` from the optical
//!   centre; with that scaling the ray parameter of a hit is its optical-axis depth, which
//!   is what the D435 reports (not the distance along the ray).
//! - Each shape's inverse pose is applied once per frame, so the per-pixel work is an
//!   analytic intersection in the shape's frame (front faces for boxes, quadratics plus caps
//!   for cylinders, capsules and balls).
//! - Each shape's image is bounded by a pixel rectangle (exact tangents of its bounding
//!   balls, box corners, near-plane clipping for solids reaching behind the lens) and binned
//!   into 16 x 16 tiles; rayon renders bands of 16 rows.
//! - The first surface along a ray sets the label, and hides what lies behind even when it
//!   is too near to return depth. Nearer than `min_depth` or farther than `max_depth` gives
//!   0; otherwise dropout and Gaussian error (RMS = Z^2 s / (fx B)) are applied, then the
//!   depth is rounded to counts. Each row draws its noise, in pixel order, from its own
//!   ChaCha stream keyed by the seed.
//! - A camera inside a solid sees nothing: the whole frame is 0, labelled with that solid.

mod error;
mod image;
mod intrinsics;
mod noise;
mod primitive;
mod ray_intersection;
mod render;
mod screen_bounds;
pub mod top_down;

use nalgebra::Isometry3;

pub use error::DepthCameraError;
pub use image::DepthImage;
pub use intrinsics::Intrinsics;
pub use noise::D435NoiseModel;
pub use primitive::scene_shapes;
pub use primitive::{Primitive, RenderShape};

/// Librealsense's default depth unit: one count is one millimetre.
pub const D435_DEPTH_UNIT: f64 = 0.001;

/// A depth camera: optics, sensor noise and output encoding.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DepthCamera {
    pub intrinsics: Intrinsics,
    pub noise: D435NoiseModel,
    /// Metres per Z16 count.
    pub depth_unit: f64,
}

impl DepthCamera {
    /// A validated camera.
    pub fn new(
        intrinsics: Intrinsics,
        noise: D435NoiseModel,
        depth_unit: f64,
    ) -> Result<Self, DepthCameraError> {
        let camera = Self {
            intrinsics,
            noise,
            depth_unit,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// The D435 in its 848 x 480 depth mode with the default noise model and 1 mm counts.
    pub fn d435_848x480() -> Self {
        Self {
            intrinsics: Intrinsics::d435_848x480(),
            noise: D435NoiseModel::default(),
            depth_unit: D435_DEPTH_UNIT,
        }
    }

    /// Checks intrinsics, noise model and that `max_depth` fits in 16-bit counts.
    pub fn validate(&self) -> Result<(), DepthCameraError> {
        self.intrinsics.validate()?;
        self.noise.validate()?;
        if !(self.depth_unit.is_finite() && self.depth_unit > 0.0) {
            return Err(DepthCameraError::InvalidDepthUnit {
                depth_unit: self.depth_unit,
                reason: "must be finite and > 0".to_owned(),
            });
        }
        if self.noise.max_depth / self.depth_unit > f64::from(u16::MAX) {
            return Err(DepthCameraError::InvalidDepthUnit {
                depth_unit: self.depth_unit,
                reason: format!(
                    "max_depth {} m needs more than 65535 counts",
                    self.noise.max_depth
                ),
            });
        }
        Ok(())
    }

    /// Renders one frame.
    ///
    /// `camera_pose` is the world pose of the optical frame (x right, y down, z forward, as
    /// librealsense). `seed` fixes the noise; rows draw from independent streams of it, so
    /// the image is bit-identical across runs and thread counts. The camera should pass
    /// [`DepthCamera::validate`]; an invalid one renders garbage but never panics.
    pub fn render(
        &self,
        shapes: &[RenderShape],
        camera_pose: &Isometry3<f64>,
        seed: u64,
    ) -> DepthImage {
        let mut out = DepthImage::default();
        self.render_into(shapes, camera_pose, seed, &mut out);
        out
    }

    /// [`DepthCamera::render`] into an existing image, reusing its buffers and this thread's
    /// culling buffers: a steady render loop allocates nothing after its first frame.
    /// Parallel over bands of rows on the current rayon pool.
    pub fn render_into(
        &self,
        shapes: &[RenderShape],
        camera_pose: &Isometry3<f64>,
        seed: u64,
        out: &mut DepthImage,
    ) {
        render::render_into(self, shapes, camera_pose, seed, out);
    }
}
