//! EdgePush's observation: a top-down depth frame above the object, labelled per pixel as
//! object top (2), table (1) or below the table's edge (0), downsampled.
//!
//! As released (REFERENCE.md section 1): the camera looks straight down from 0.35 m above
//! the object with a 74 degree (vertical) field of view; the depth is median-filtered
//! (3 x 3) and labelled by depth alone, as on the real camera (no ground truth), then
//! reduced to 64 x 48 by the majority label of each 2 x 2 block (ties to the higher label).
//!
//! Image axes: column u grows with world +x, row v with world -y (the optical frame is the
//! world frame turned half a turn about x), so the image is a map of the table seen from
//! above with +y up. Pixel `(u, v)` of the output is element `v * 64 + u`.

use crate::{D435_DEPTH_UNIT, D435NoiseModel, DepthCamera, DepthImage, Intrinsics, RenderShape};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Label of a pixel whose surface is below the table top (floor, or nothing).
pub const LABEL_BEYOND_EDGE: u8 = 0;
/// Label of a pixel on the table top.
pub const LABEL_TABLE: u8 = 1;
/// Label of a pixel on something standing on the table (the object's top).
pub const LABEL_OBJECT: u8 = 2;

/// The virtual top-down camera of EdgePush and its labelling.
#[derive(Debug, Clone, PartialEq)]
pub struct TopDownDepth {
    /// The rendering camera (twice the output resolution).
    pub camera: DepthCamera,
    /// Height of the optical centre above the object's centre, m.
    pub height: f64,
    /// Depth band around the table top labelled as table, m: nearer is object, farther
    /// is beyond the edge. Half the thinnest plate (0.03 m).
    pub label_band: f64,
}

impl TopDownDepth {
    /// Output columns.
    pub const WIDTH: usize = 64;
    /// Output rows.
    pub const HEIGHT: usize = 48;

    /// The released observation: 128 x 96 render, 74 degree vertical field of view,
    /// 0.35 m above the object, D435 noise.
    pub fn released() -> Self {
        let (w, h) = (2 * Self::WIDTH as u32, 2 * Self::HEIGHT as u32);
        let f = 0.5 * f64::from(h) / (0.5 * 74f64.to_radians()).tan();
        Self {
            camera: DepthCamera {
                intrinsics: Intrinsics {
                    width: w,
                    height: h,
                    fx: f,
                    fy: f,
                    cx: 0.5 * f64::from(w) - 0.5,
                    cy: 0.5 * f64::from(h) - 0.5,
                },
                noise: D435NoiseModel::default(),
                depth_unit: D435_DEPTH_UNIT,
            },
            height: 0.35,
            label_band: 0.015,
        }
    }

    /// World pose of the optical frame above `object`.
    pub fn camera_pose(&self, object: &Isometry3<f64>) -> Isometry3<f64> {
        let p = object.translation.vector + Vector3::z() * self.height;
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    /// The raw frame (depth and ground-truth body labels) above `object`.
    pub fn render(&self, shapes: &[RenderShape], object: &Isometry3<f64>, seed: u64) -> DepthImage {
        self.camera.render(shapes, &self.camera_pose(object), seed)
    }

    /// Per-pixel labels of a rendered frame at full resolution, from depth alone:
    /// `table_depth` is the optical depth of the table top.
    pub fn label_frame(&self, frame: &DepthImage, table_depth: f64) -> Vec<u8> {
        let (w, h) = (frame.width as usize, frame.height as usize);
        let depth: Vec<f64> = frame
            .data
            .iter()
            .map(|&c| {
                if c == 0 {
                    f64::INFINITY
                } else {
                    f64::from(c) * frame.depth_unit
                }
            })
            .collect();
        let mut out = vec![LABEL_BEYOND_EDGE; w * h];
        let mut window = [0.0f64; 9];
        for v in 0..h {
            for u in 0..w {
                let mut n = 0;
                for dv in [-1isize, 0, 1] {
                    for du in [-1isize, 0, 1] {
                        let uu = (u as isize + du).clamp(0, w as isize - 1) as usize;
                        let vv = (v as isize + dv).clamp(0, h as isize - 1) as usize;
                        window[n] = depth[vv * w + uu];
                        n += 1;
                    }
                }
                window.sort_unstable_by(f64::total_cmp);
                let d = window[4];
                out[v * w + u] = if d < table_depth - self.label_band {
                    LABEL_OBJECT
                } else if d <= table_depth + self.label_band {
                    LABEL_TABLE
                } else {
                    LABEL_BEYOND_EDGE
                };
            }
        }
        out
    }

    /// Halves a label image: each output pixel takes the majority of its 2 x 2 block.
    pub fn downsample(labels: &[u8], width: usize, height: usize) -> Vec<f32> {
        let (ow, oh) = (width / 2, height / 2);
        let mut out = Vec::with_capacity(ow * oh);
        for v in 0..oh {
            for u in 0..ow {
                let mut count = [0u8; 3];
                for (dv, du) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    count[labels[(2 * v + dv) * width + 2 * u + du].min(2) as usize] += 1;
                }
                // `max_by_key` keeps the last of equal maxima: ties go to the higher label.
                let best = (0..3).max_by_key(|&l| count[l]).unwrap_or(0);
                out.push(best as f32);
            }
        }
        out
    }

    /// The observation above `object` on a table whose top is at `table_top` (world z):
    /// `WIDTH * HEIGHT` labels as `f32`, row-major.
    pub fn observe(
        &self,
        shapes: &[RenderShape],
        object: &Isometry3<f64>,
        table_top: f64,
        seed: u64,
    ) -> Vec<f32> {
        let frame = self.render(shapes, object, seed);
        let table_depth = self.camera_pose(object).translation.z - table_top;
        let labels = self.label_frame(&frame, table_depth);
        Self::downsample(&labels, frame.width as usize, frame.height as usize)
    }
}
