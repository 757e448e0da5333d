//! The ray caster: per-frame shape preparation, tile binning and the parallel pixel loop.

use std::cell::RefCell;

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::DepthCamera;
use super::image::DepthImage;
use super::noise::RowNoise;
use super::primitive::{Primitive, RenderShape};
use super::ray_intersection;
use super::screen_bounds::{self, PixelRect, Projection};

/// Tile edge in pixels. Tiles are binned per shape; a band of `TILE` rows is one rayon task.
pub(crate) const TILE: u32 = 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Cuboid,
    Cylinder,
    Capsule,
    Sphere,
}

/// A shape with the camera ray pre-transformed into its frame: pixel `(u, v)` casts
/// `origin + t * (d0 + u * du + v * dv)`, and `t` is the optical-axis depth because the
/// camera-frame direction `((u - cx) / fx, (v - cy) / fy, 1)` has unit z.
#[derive(Debug, Clone, Copy)]
struct PreparedShape {
    kind: Kind,
    label: u16,
    origin: [f64; 3],
    d0: [f64; 3],
    du: [f64; 3],
    dv: [f64; 3],
    /// Cuboid: half extents. Sphere: `|origin|^2 - r^2`. Cylinder, capsule: radius, half height.
    params: [f64; 3],
    /// Cuboid only: the faces that face the camera (see [`ray_intersection::CuboidFaces`]).
    faces: ray_intersection::CuboidFaces,
}

/// Buffers reused across frames so that a steady render loop does not allocate.
#[derive(Default)]
struct FrameScratch {
    shapes: Vec<PreparedShape>,
    rects: Vec<PixelRect>,
    tile_start: Vec<u32>,
    tile_cursor: Vec<u32>,
    tile_entries: Vec<u32>,
}

thread_local! {
    static SCRATCH: RefCell<FrameScratch> = RefCell::new(FrameScratch::default());
}

pub(crate) fn render_into(
    camera: &DepthCamera,
    shapes: &[RenderShape],
    camera_pose: &Isometry3<f64>,
    seed: u64,
    out: &mut DepthImage,
) {
    let intr = &camera.intrinsics;
    out.reshape(intr.width, intr.height, camera.depth_unit);
    if intr.width == 0 || intr.height == 0 {
        return;
    }
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut scratch) => render_with(camera, shapes, camera_pose, seed, out, &mut scratch),
        // Re-entered on this thread (a rayon worker stole another render while waiting):
        // fall back to fresh buffers rather than share.
        Err(_) => render_with(
            camera,
            shapes,
            camera_pose,
            seed,
            out,
            &mut FrameScratch::default(),
        ),
    });
}

fn render_with(
    camera: &DepthCamera,
    shapes: &[RenderShape],
    camera_pose: &Isometry3<f64>,
    seed: u64,
    out: &mut DepthImage,
    scratch: &mut FrameScratch,
) {
    let intr = camera.intrinsics;
    if let Some(label) = prepare(camera, shapes, camera_pose, scratch) {
        // The lens is inside a solid: every ray is blocked at distance 0.
        out.data.fill(0);
        out.labels.fill(label);
        return;
    }
    bin_into_tiles(intr.width, intr.height, scratch);

    let tiles_x = intr.width.div_ceil(TILE);
    let band_len = (intr.width * TILE) as usize;
    let frame = Frame {
        camera,
        seed,
        tiles_x,
        shapes: &scratch.shapes,
        tile_start: &scratch.tile_start,
        tile_entries: &scratch.tile_entries,
        rms_per_z2: camera.noise.rms_at(1.0, intr.fx),
        counts_per_metre: 1.0 / camera.depth_unit,
    };
    out.data
        .par_chunks_mut(band_len)
        .zip(out.labels.par_chunks_mut(band_len))
        .enumerate()
        .for_each(|(band, (depth, labels))| frame.render_band(band as u32, depth, labels));
}

/// Fills `scratch.shapes` and `scratch.rects` with the visible shapes, grouped by kind.
/// Returns the label of a shape that contains the camera, if any.
fn prepare(
    camera: &DepthCamera,
    shapes: &[RenderShape],
    camera_pose: &Isometry3<f64>,
    scratch: &mut FrameScratch,
) -> Option<u16> {
    let intr = &camera.intrinsics;
    scratch.shapes.clear();
    scratch.rects.clear();
    let world_to_camera = camera_pose.inverse();
    let d0_cam = Vector3::new(-intr.cx / intr.fx, -intr.cy / intr.fy, 1.0);
    let du_cam = Vector3::new(1.0 / intr.fx, 0.0, 0.0);
    let dv_cam = Vector3::new(0.0, 1.0 / intr.fy, 0.0);
    for kind in [Kind::Cuboid, Kind::Cylinder, Kind::Capsule, Kind::Sphere] {
        for shape in shapes.iter().filter(|s| kind_of(&s.primitive) == kind) {
            let shape_in_camera = world_to_camera * shape.pose;
            let camera_in_shape = shape_in_camera.inverse();
            let origin = camera_in_shape.translation.vector;
            if shape.primitive.contains_local_point(&origin) {
                return Some(shape.label);
            }
            let Some(rect) = pixel_rect(&shape.primitive, &shape_in_camera, intr) else {
                continue;
            };
            let rot = camera_in_shape.rotation;
            let params = match shape.primitive {
                Primitive::Cuboid { half_extents } => half_extents.into(),
                Primitive::Cylinder {
                    radius,
                    half_height,
                }
                | Primitive::Capsule {
                    radius,
                    half_height,
                } => [radius, half_height, 0.0],
                Primitive::Sphere { radius } => [origin.norm_squared() - radius * radius, 0.0, 0.0],
            };
            scratch.shapes.push(PreparedShape {
                kind,
                label: shape.label,
                origin: origin.into(),
                d0: (rot * d0_cam).into(),
                du: (rot * du_cam).into(),
                dv: (rot * dv_cam).into(),
                params,
                faces: match shape.primitive {
                    Primitive::Cuboid { half_extents } => {
                        ray_intersection::CuboidFaces::new(origin.into(), half_extents.into())
                    }
                    _ => ray_intersection::CuboidFaces::default(),
                },
            });
            scratch.rects.push(rect);
        }
    }
    None
}

fn kind_of(p: &Primitive) -> Kind {
    match p {
        Primitive::Cuboid { .. } => Kind::Cuboid,
        Primitive::Cylinder { .. } => Kind::Cylinder,
        Primitive::Capsule { .. } => Kind::Capsule,
        Primitive::Sphere { .. } => Kind::Sphere,
    }
}

fn pixel_rect(
    primitive: &Primitive,
    shape_in_camera: &Isometry3<f64>,
    intr: &super::Intrinsics,
) -> Option<PixelRect> {
    let centre = Point3::from(shape_in_camera.translation.vector);
    let axis = |k: usize| shape_in_camera.rotation * Vector3::ith(k, 1.0);
    let projection = match *primitive {
        Primitive::Cuboid { half_extents } => {
            let corners =
                screen_bounds::box_corners(&centre, [axis(0), axis(1), axis(2)], &half_extents);
            screen_bounds::cuboid(&corners, &centre, half_extents.norm())
        }
        Primitive::Cylinder {
            radius,
            half_height,
        }
        | Primitive::Capsule {
            radius,
            half_height,
        } => {
            // A cylinder lies inside the capsule with the same radius and half height.
            let offset = axis(2) * half_height;
            screen_bounds::ball_pair(&(centre + offset), &(centre - offset), radius)
        }
        Primitive::Sphere { radius } => screen_bounds::sphere(&centre, radius),
    };
    if let Projection::Behind = projection {
        return None;
    }
    screen_bounds::pixel_rect(&projection, intr)
}

/// Per-tile shape lists in compressed rows: tile `i` holds
/// `tile_entries[tile_start[i]..tile_start[i + 1]]`, ascending, hence grouped by kind.
fn bin_into_tiles(width: u32, height: u32, scratch: &mut FrameScratch) {
    let tiles_x = width.div_ceil(TILE) as usize;
    let tiles_y = height.div_ceil(TILE) as usize;
    let n_tiles = tiles_x * tiles_y;
    let tile_range = |r: &PixelRect| {
        (
            (r.u0 / TILE) as usize..=(r.u1 / TILE) as usize,
            (r.v0 / TILE) as usize..=(r.v1 / TILE) as usize,
        )
    };
    scratch.tile_start.clear();
    scratch.tile_start.resize(n_tiles + 1, 0);
    for rect in &scratch.rects {
        let (xs, ys) = tile_range(rect);
        for ty in ys {
            for tx in xs.clone() {
                scratch.tile_start[ty * tiles_x + tx + 1] += 1;
            }
        }
    }
    for i in 0..n_tiles {
        scratch.tile_start[i + 1] += scratch.tile_start[i];
    }
    scratch.tile_cursor.clear();
    scratch
        .tile_cursor
        .extend_from_slice(&scratch.tile_start[..n_tiles]);
    scratch.tile_entries.clear();
    scratch
        .tile_entries
        .resize(scratch.tile_start[n_tiles] as usize, 0);
    for (index, rect) in scratch.rects.iter().enumerate() {
        let (xs, ys) = tile_range(rect);
        for ty in ys {
            for tx in xs.clone() {
                let cursor = &mut scratch.tile_cursor[ty * tiles_x + tx];
                scratch.tile_entries[*cursor as usize] = index as u32;
                *cursor += 1;
            }
        }
    }
}

/// Read-only state shared by the band tasks of one frame.
struct Frame<'a> {
    camera: &'a DepthCamera,
    seed: u64,
    tiles_x: u32,
    shapes: &'a [PreparedShape],
    tile_start: &'a [u32],
    tile_entries: &'a [u32],
    /// `rms_at(z) = rms_per_z2 * z^2`, hoisted out of the pixel loop.
    rms_per_z2: f64,
    counts_per_metre: f64,
}

impl Frame<'_> {
    fn render_band(&self, band: u32, depth: &mut [u16], labels: &mut [u16]) {
        let width = self.camera.intrinsics.width;
        let noise = &self.camera.noise;
        let noisy = noise.enabled;
        let rows = depth.len() / width as usize;
        for r in 0..rows {
            let v = band * TILE + r as u32;
            let row_start = r * width as usize;
            let mut rng = noisy.then(|| RowNoise::new(self.seed, v));
            for tx in 0..self.tiles_x {
                let tile = (band * self.tiles_x + tx) as usize;
                let list = &self.tile_entries
                    [self.tile_start[tile] as usize..self.tile_start[tile + 1] as usize];
                let u0 = tx * TILE;
                let span = (TILE.min(width - u0)) as usize;
                let mut t = [f64::INFINITY; TILE as usize];
                let mut hit_label = [0u16; TILE as usize];
                for &index in list {
                    self.trace_span(&self.shapes[index as usize], u0, v, &mut t, &mut hit_label);
                }
                let base = row_start + u0 as usize;
                for k in 0..span {
                    depth[base + k] = self.measure(t[k], rng.as_mut());
                    labels[base + k] = hit_label[k];
                }
            }
        }
    }

    /// Casts one shape against the 16 pixels `u0..u0 + 16` of row `v`, keeping the nearer
    /// hit per pixel. Shape-outer, pixel-inner takes the per-shape dispatch out of the pixel
    /// loop.
    #[inline(always)]
    fn trace_span(
        &self,
        s: &PreparedShape,
        u0: u32,
        v: u32,
        t: &mut [f64; TILE as usize],
        hit_label: &mut [u16; TILE as usize],
    ) {
        let v = f64::from(v);
        let u0 = f64::from(u0);
        let row = [
            s.d0[0] + v * s.dv[0] + u0 * s.du[0],
            s.d0[1] + v * s.dv[1] + u0 * s.du[1],
            s.d0[2] + v * s.dv[2] + u0 * s.du[2],
        ];
        macro_rules! span {
            ($hit:expr) => {
                for k in 0..TILE as usize {
                    let kf = k as f64;
                    let d = [
                        row[0] + kf * s.du[0],
                        row[1] + kf * s.du[1],
                        row[2] + kf * s.du[2],
                    ];
                    #[allow(clippy::redundant_closure_call)]
                    let hit = ($hit)(d);
                    if hit < t[k] {
                        t[k] = hit;
                        hit_label[k] = s.label;
                    }
                }
            };
        }
        let o = s.origin;
        let p = s.params;
        match s.kind {
            Kind::Cuboid => match s.faces.count {
                // Specialised by face count so the common one-face case (camera above a
                // table or floor) runs without the face loop.
                1 => span!(|d| ray_intersection::cuboid_front_faces::<1>(o, d, p, &s.faces)),
                2 => span!(|d| ray_intersection::cuboid_front_faces::<2>(o, d, p, &s.faces)),
                _ => span!(|d| ray_intersection::cuboid_front_faces::<3>(o, d, p, &s.faces)),
            },
            Kind::Cylinder => span!(|d| ray_intersection::cylinder(o, d, p[0], p[1])),
            Kind::Capsule => span!(|d| ray_intersection::capsule(o, d, p[0], p[1])),
            Kind::Sphere => span!(|d| ray_intersection::sphere(o, d, p[0])),
        }
    }

    /// True depth to Z16 counts: range gate, then dropout and Gaussian error when enabled.
    #[inline(always)]
    fn measure(&self, z: f64, rng: Option<&mut RowNoise>) -> u16 {
        let noise = &self.camera.noise;
        if !(z >= noise.min_depth && z <= noise.max_depth) {
            return 0;
        }
        let mut measured = z;
        if let Some(rng) = rng {
            if noise.dropout_probability > 0.0 && rng.uniform() < noise.dropout_probability {
                return 0;
            }
            measured += self.rms_per_z2 * z * z * rng.standard_normal();
        }
        let counts = (measured * self.counts_per_metre).round();
        if (1.0..=f64::from(u16::MAX)).contains(&counts) {
            counts as u16
        } else {
            0
        }
    }
}
