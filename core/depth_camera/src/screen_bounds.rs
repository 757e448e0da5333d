//! Conservative pixel rectangles covering a shape's image, for screen-space culling.

use nalgebra::{Point3, Vector3};

use super::intrinsics::Intrinsics;

/// Inclusive pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PixelRect {
    pub u0: u32,
    pub u1: u32,
    pub v0: u32,
    pub v1: u32,
}

/// Range of `x / z` (normalised image coordinate) a set of camera-frame points spans.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SlopeRect {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
}

/// Where a bounding volume lies relative to the camera's image plane.
pub(crate) enum Projection {
    /// Entirely behind the camera: nothing to draw.
    Behind,
    /// Crosses the plane z = 0: its image is unbounded, draw it everywhere.
    Unbounded,
    /// In front of the camera, covering these slopes.
    Slopes(SlopeRect),
}

impl SlopeRect {
    fn union(self, other: SlopeRect) -> SlopeRect {
        SlopeRect {
            x_min: self.x_min.min(other.x_min),
            x_max: self.x_max.max(other.x_max),
            y_min: self.y_min.min(other.y_min),
            y_max: self.y_max.max(other.y_max),
        }
    }

    fn intersection(self, other: SlopeRect) -> SlopeRect {
        SlopeRect {
            x_min: self.x_min.max(other.x_min),
            x_max: self.x_max.min(other.x_max),
            y_min: self.y_min.max(other.y_min),
            y_max: self.y_max.min(other.y_max),
        }
    }
}

/// Tangent slopes of the disc (centre `(a, z)`, radius `r`, `z > r`) seen from the origin:
/// the exact range of `a / z` over the disc.
fn disc_slopes(a: f64, z: f64, r: f64) -> (f64, f64) {
    let tan_centre = a / z;
    let tan_half = r / (a * a + z * z - r * r).sqrt();
    let lo = (tan_centre - tan_half) / (1.0 + tan_centre * tan_half);
    let hi = (tan_centre + tan_half) / (1.0 - tan_centre * tan_half);
    (lo, hi)
}

/// Image of a ball. A ball's x/z range equals its xz-silhouette disc's range, so the
/// rectangle is exact.
pub(crate) fn ball(centre: &Point3<f64>, radius: f64) -> Projection {
    if centre.z < -radius {
        return Projection::Behind;
    }
    // A small margin keeps the tangent formula away from its pole at z = r.
    if centre.z <= radius * (1.0 + 1e-9) + 1e-9 {
        return Projection::Unbounded;
    }
    let (x_min, x_max) = disc_slopes(centre.x, centre.z, radius);
    let (y_min, y_max) = disc_slopes(centre.y, centre.z, radius);
    Projection::Slopes(SlopeRect {
        x_min,
        x_max,
        y_min,
        y_max,
    })
}

/// Image of the convex hull of two balls (capsule, or a cylinder inside its capsule):
/// x/z is linear-fractional, so its extremes over a convex hull are those over the balls.
pub(crate) fn ball_pair(a: &Point3<f64>, b: &Point3<f64>, radius: f64) -> Projection {
    let exact = match (ball(a, radius), ball(b, radius)) {
        (Projection::Behind, Projection::Behind) => Projection::Behind,
        (Projection::Slopes(ra), Projection::Slopes(rb)) => Projection::Slopes(ra.union(rb)),
        _ => Projection::Unbounded,
    };
    let r = Vector3::repeat(radius);
    round(exact, a.inf(b) - r, a.sup(b) + r)
}

/// Image of a single ball, clipped to the near plane when it reaches behind the lens.
pub(crate) fn sphere(centre: &Point3<f64>, radius: f64) -> Projection {
    let r = Vector3::repeat(radius);
    round(ball(centre, radius), centre - r, centre + r)
}

/// Depth of the near clipping plane for solids that reach behind the lens, metres. Only a
/// solid that a ray enters and leaves within this distance of the lens is lost, and any
/// return from there would be far below the D435's minimum depth anyway.
pub(crate) const NEAR_CLIP: f64 = 1e-4;

/// Image of the part of a box (eight corners indexed by axis bits, as from
/// [`box_corners`]) in front of the near plane `z = NEAR_CLIP`: the slopes of the corners in
/// front and of the points where edges cross the plane. Exact for the clipped box.
pub(crate) fn clipped_box(corners: &[Point3<f64>; 8]) -> Projection {
    let mut rect = SlopeRect {
        x_min: f64::INFINITY,
        x_max: f64::NEG_INFINITY,
        y_min: f64::INFINITY,
        y_max: f64::NEG_INFINITY,
    };
    let mut add = |p: &Point3<f64>| {
        rect.x_min = rect.x_min.min(p.x / p.z);
        rect.x_max = rect.x_max.max(p.x / p.z);
        rect.y_min = rect.y_min.min(p.y / p.z);
        rect.y_max = rect.y_max.max(p.y / p.z);
    };
    let mut any = false;
    for (i, a) in corners.iter().enumerate() {
        if a.z >= NEAR_CLIP {
            add(a);
            any = true;
        }
        for k in 0..3 {
            let j = i ^ (1 << k);
            let b = &corners[j];
            if j > i && (a.z - NEAR_CLIP) * (b.z - NEAR_CLIP) < 0.0 {
                let f = (NEAR_CLIP - a.z) / (b.z - a.z);
                let mut p = a + (b - a) * f;
                p.z = NEAR_CLIP;
                add(&p);
            }
        }
    }
    if any {
        Projection::Slopes(rect)
    } else {
        Projection::Behind
    }
}

/// Image of a box, tightened by its bounding ball when the ball lies in front.
pub(crate) fn cuboid(corners: &[Point3<f64>; 8], centre: &Point3<f64>, radius: f64) -> Projection {
    match (ball(centre, radius), clipped_box(corners)) {
        (Projection::Behind, _) | (_, Projection::Behind) => Projection::Behind,
        (Projection::Slopes(a), Projection::Slopes(b)) => Projection::Slopes(a.intersection(b)),
        (_, box_rect) => box_rect,
    }
}

/// Image of a round solid from its exact ball-based projection, or, when that crosses the
/// camera plane, from its camera-frame bounding box clipped to the near plane.
pub(crate) fn round(exact: Projection, aabb_min: Point3<f64>, aabb_max: Point3<f64>) -> Projection {
    match exact {
        Projection::Unbounded => {
            let centre = nalgebra::center(&aabb_min, &aabb_max);
            let half = (aabb_max - aabb_min) * 0.5;
            clipped_box(&box_corners(
                &centre,
                [Vector3::x(), Vector3::y(), Vector3::z()],
                &half,
            ))
        }
        other => other,
    }
}

/// Pixels whose ray slopes `((u - cx) / fx, (v - cy) / fy)` fall inside the slope
/// rectangle, grown by one pixel against rounding. `None` when off screen.
pub(crate) fn pixel_rect(projection: &Projection, intr: &Intrinsics) -> Option<PixelRect> {
    let full = PixelRect {
        u0: 0,
        u1: intr.width - 1,
        v0: 0,
        v1: intr.height - 1,
    };
    let rect = match projection {
        Projection::Behind => return None,
        Projection::Unbounded => return Some(full),
        Projection::Slopes(rect) => rect,
    };
    let span = |lo: f64, hi: f64, f: f64, c: f64, n: u32| -> Option<(u32, u32)> {
        let a = (c + f * lo).floor() - 1.0;
        let b = (c + f * hi).ceil() + 1.0;
        let last = f64::from(n - 1);
        if !(a <= last && b >= 0.0) {
            return None;
        }
        Some((a.max(0.0) as u32, b.min(last) as u32))
    };
    let (u0, u1) = span(rect.x_min, rect.x_max, intr.fx, intr.cx, intr.width)?;
    let (v0, v1) = span(rect.y_min, rect.y_max, intr.fy, intr.cy, intr.height)?;
    Some(PixelRect { u0, u1, v0, v1 })
}

/// The eight corners of a box in the camera frame.
pub(crate) fn box_corners(
    centre: &Point3<f64>,
    axes: [Vector3<f64>; 3],
    half_extents: &Vector3<f64>,
) -> [Point3<f64>; 8] {
    let mut out = [*centre; 8];
    for (i, p) in out.iter_mut().enumerate() {
        for (k, axis) in axes.iter().enumerate() {
            let sign = if (i >> k) & 1 == 1 { 1.0 } else { -1.0 };
            *p += axis * (sign * half_extents[k]);
        }
    }
    out
}
