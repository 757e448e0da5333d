//! Analytic ray/primitive intersections in the primitive's own frame.
//!
//! The ray is `o + t * d` with `d` not normalised: the renderer scales it so that `t` is the
//! optical-axis depth of the hit. Every function returns the entry `t`, or `f64::INFINITY`
//! for a miss or a hit behind the origin. The origin must lie outside the shape (the
//! renderer handles a camera inside a solid separately), so the entry is the visible surface.

/// Slab test against the box `|x| <= h.x, |y| <= h.y, |z| <= h.z` (reference for the
/// front-face test, used in tests).
#[cfg(test)]
#[inline(always)]
pub(crate) fn cuboid_slab(o: [f64; 3], d: [f64; 3], h: [f64; 3]) -> f64 {
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = f64::INFINITY;
    for i in 0..3 {
        // d[i] == 0 gives +-inf, which the min/max below handle like any other slab.
        let inv = 1.0 / d[i];
        let t1 = (-h[i] - o[i]) * inv;
        let t2 = (h[i] - o[i]) * inv;
        t_near = t_near.max(t1.min(t2));
        t_far = t_far.min(t1.max(t2));
    }
    if t_near <= t_far && t_far > 0.0 {
        t_near.max(0.0)
    } else {
        f64::INFINITY
    }
}

/// The faces of a box that face a camera outside it, fixed for a frame. A ray from outside
/// enters through a face whose plane has the camera on its outer side, so only these (one
/// to three) need testing: one division each instead of the slab test's three.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct CuboidFaces {
    pub count: u8,
    /// Axis of each front face.
    axis: [usize; 3],
    /// Signed distance from the camera to each front face's plane along its axis.
    offset: [f64; 3],
}

impl CuboidFaces {
    pub(crate) fn new(o: [f64; 3], h: [f64; 3]) -> Self {
        let mut faces = Self::default();
        for i in 0..3 {
            if o[i].abs() > h[i] {
                let n = faces.count as usize;
                faces.axis[n] = i;
                faces.offset[n] = h[i].copysign(o[i]) - o[i];
                faces.count += 1;
            }
        }
        faces
    }
}

/// Entry through the first `N` front faces of the box `|x_i| <= h_i` (`N = faces.count`).
#[inline(always)]
pub(crate) fn cuboid_front_faces<const N: usize>(
    o: [f64; 3],
    d: [f64; 3],
    h: [f64; 3],
    faces: &CuboidFaces,
) -> f64 {
    let mut best = f64::INFINITY;
    for f in 0..N {
        let i = faces.axis[f];
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        // A ray parallel to the face gives +-inf or NaN, and both fail the tests below.
        let t = faces.offset[f] / d[i];
        let inside = (o[j] + t * d[j]).abs() <= h[j] && (o[k] + t * d[k]).abs() <= h[k];
        if t > 0.0 && inside && t < best {
            best = t;
        }
    }
    best
}

/// Ball of radius r about the origin; `c = |o|^2 - r^2` is constant per frame.
#[inline(always)]
pub(crate) fn sphere(o: [f64; 3], d: [f64; 3], c: f64) -> f64 {
    let a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2];
    let disc = b * b - a * c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let t = (-b - disc.sqrt()) / a;
    if t > 0.0 { t } else { f64::INFINITY }
}

/// Flat-capped cylinder: the intersection of the infinite cylinder `x^2 + y^2 <= r^2` and
/// the slab `|z| <= hh`, both convex, so the hit interval is the overlap of the two.
#[inline(always)]
pub(crate) fn cylinder(o: [f64; 3], d: [f64; 3], radius: f64, half_height: f64) -> f64 {
    let a = d[0] * d[0] + d[1] * d[1];
    let b = o[0] * d[0] + o[1] * d[1];
    let c = o[0] * o[0] + o[1] * o[1] - radius * radius;
    let (mut t_near, mut t_far) = if a > 1e-300 {
        let disc = b * b - a * c;
        if disc < 0.0 {
            return f64::INFINITY;
        }
        let s = disc.sqrt();
        ((-b - s) / a, (-b + s) / a)
    } else if c <= 0.0 {
        // Parallel to the axis and inside the radius: only the caps bound the hit.
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        return f64::INFINITY;
    };
    let inv = 1.0 / d[2];
    let t1 = (-half_height - o[2]) * inv;
    let t2 = (half_height - o[2]) * inv;
    t_near = t_near.max(t1.min(t2));
    t_far = t_far.min(t1.max(t2));
    if t_near <= t_far && t_far > 0.0 {
        t_near.max(0.0)
    } else {
        f64::INFINITY
    }
}

/// Capsule = finite cylinder side plus two end balls. A ray missing the infinite cylinder
/// misses the capsule; otherwise the side hit counts if it lies between the end circles,
/// else the entry is the nearer end-ball hit.
#[inline(always)]
pub(crate) fn capsule(o: [f64; 3], d: [f64; 3], radius: f64, half_height: f64) -> f64 {
    let a = d[0] * d[0] + d[1] * d[1];
    let b = o[0] * d[0] + o[1] * d[1];
    let r2 = radius * radius;
    let c = o[0] * o[0] + o[1] * o[1] - r2;
    if a > 1e-300 {
        let disc = b * b - a * c;
        if disc < 0.0 {
            return f64::INFINITY;
        }
        let t = (-b - disc.sqrt()) / a;
        let z = o[2] + t * d[2];
        if z.abs() <= half_height {
            return if t > 0.0 { t } else { f64::INFINITY };
        }
    } else if c > 0.0 {
        return f64::INFINITY;
    }
    let top = [o[0], o[1], o[2] - half_height];
    let bottom = [o[0], o[1], o[2] + half_height];
    let c_top = top[0] * top[0] + top[1] * top[1] + top[2] * top[2] - r2;
    let c_bottom = bottom[0] * bottom[0] + bottom[1] * bottom[1] + bottom[2] * bottom[2] - r2;
    sphere(top, d, c_top).min(sphere(bottom, d, c_bottom))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn front_faces_agree_with_the_slab_test() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut hits = 0;
        for _ in 0..200_000 {
            let h: [f64; 3] = std::array::from_fn(|_| rng.random_range(0.0..0.5));
            let o: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
            if (0..3).all(|i| o[i].abs() <= h[i]) {
                continue;
            }
            // Aim roughly at the box so that about half the rays hit.
            let d: [f64; 3] = std::array::from_fn(|i| -o[i] + rng.random_range(-0.6..0.6));
            let faces = CuboidFaces::new(o, h);
            let t = match faces.count {
                1 => cuboid_front_faces::<1>(o, d, h, &faces),
                2 => cuboid_front_faces::<2>(o, d, h, &faces),
                _ => cuboid_front_faces::<3>(o, d, h, &faces),
            };
            let reference = cuboid_slab(o, d, h);
            if reference.is_finite() {
                hits += 1;
                assert!((t - reference).abs() < 1e-9, "o {o:?} d {d:?} h {h:?}");
            } else {
                assert!(t.is_infinite(), "o {o:?} d {d:?} h {h:?}: {t}");
            }
        }
        assert!(hits > 50_000, "{hits}");
    }
}
