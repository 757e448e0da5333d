//! The table plane: seeded RANSAC over voxel centroids, then a least-squares refit.

use nalgebra::{Matrix3, Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::PerceptionConfig;
use crate::point_cloud::{VoxelCloud, floor_i64};

/// The plane `normal . x = offset` (unit normal pointing up, base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: Vector3<f64>,
    pub offset: f64,
}

impl Plane {
    /// Signed height of `p` above the plane, m.
    #[inline]
    pub fn height(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }

    /// In-plane axes `(u, v)`: `u` is the base frame's x projected on the plane, and
    /// `(u, v, normal)` is right-handed, so counter-clockwise in `(u, v)` is counter-clockwise
    /// seen from above.
    pub fn axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.normal;
        let seed = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = (seed - n * n.dot(&seed)).normalize();
        (u, n.cross(&u))
    }

    /// The point of the plane nearest the base origin.
    pub fn origin(&self) -> Point3<f64> {
        Point3::from(self.normal * self.offset)
    }
}

/// A fitted plane with its support.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    pub plane: Plane,
    /// Voxels within the threshold of the final plane.
    pub inliers: usize,
    /// RMS distance of those voxels, m.
    pub rms: f64,
}

/// Inlier threshold of a point at optical depth `z`.
#[inline]
pub(crate) fn plane_threshold(config: &PerceptionConfig, z: f64, fx: f64) -> f64 {
    config
        .plane_threshold
        .max(config.noise_sigmas * config.depth_rms(z, fx))
}

/// Finds the table: up to [`MAX_PLANE_CANDIDATES`] near-horizontal planes are extracted one
/// after the other (RANSAC on what the previous ones left, least-squares refit), and the one
/// with the most support in the central half of the image wins. The camera is aimed at the
/// table it works on; a floor or a second table seen past its edges may have more points
/// overall but not under the view's centre. Planes outside `table_height_range` (the floor
/// a small table stands on) are never the table. `Err((best inliers, voxels))` when no
/// candidate reaches `plane_min_inliers`.
pub(crate) fn fit_table_plane(
    voxels: &VoxelCloud,
    fx: f64,
    config: &PerceptionConfig,
    rng: &mut ChaCha8Rng,
) -> Result<PlaneFit, (usize, usize)> {
    struct Extracted {
        fit: PlaneFit,
        /// Height of the plane under the base origin, m.
        z: f64,
        /// Within `table_height_range`.
        eligible: bool,
        area: f64,
        /// Pixels of the central half of the image on the plane.
        central: usize,
    }
    let n = voxels.len();
    let thresholds: Vec<f64> = voxels
        .depths
        .iter()
        .map(|&z| plane_threshold(config, z, fx))
        .collect();
    let mut free: Vec<usize> = (0..n).collect();
    let mut planes: Vec<Extracted> = Vec::new();
    let mut most_inliers = 0;
    for _ in 0..MAX_PLANE_CANDIDATES {
        let Some(fit) = ransac_plane(voxels, &thresholds, &free, config, rng) else {
            break;
        };
        most_inliers = most_inliers.max(fit.inliers);
        if fit.inliers < config.plane_min_inliers {
            break;
        }
        free.retain(|&i| fit.plane.height(&voxels.points[i]).abs() >= thresholds[i]);
        let z = fit.plane.offset / fit.plane.normal.z;
        let eligible = config
            .table_height_range
            .is_none_or(|[lo, hi]| (lo..=hi).contains(&z));
        let area = inlier_area(voxels, &thresholds, &fit.plane, config.voxel_size);
        // Pixels, not voxels: a far floor has more voxels per pixel than a near table.
        let central: usize = (0..n)
            .filter(|&i| {
                voxels.central[i] && fit.plane.height(&voxels.points[i]).abs() < thresholds[i]
            })
            .map(|i| voxels.counts[i] as usize)
            .sum();
        planes.push(Extracted {
            fit,
            z,
            eligible,
            area,
            central,
        });
    }
    // A plane no larger than an object, standing less than an object's height above a larger
    // plane that could be the table, is an object's top (a plate), not a table; unless it holds
    // most of what the camera sees: close above a table (the hand just placed something) the
    // visible patch of table is small, while an object's top fills the view only from a
    // distance no observation pose takes. A small table alone on the floor has nothing
    // eligible below it.
    let object_top = |p: &Extracted| {
        p.area <= 0.5 * config.object_max_extent.powi(2)
            && 2 * p.fit.inliers < n
            && planes.iter().any(|below| {
                below.eligible
                    && below.area > p.area
                    && (0.0..=config.object_max_height).contains(&(p.z - below.z))
            })
    };
    let candidates: Vec<&Extracted> = planes
        .iter()
        .filter(|p| p.eligible && !object_top(p))
        .collect();
    let strongest = candidates.iter().map(|c| c.central).max().unwrap_or(0);
    // A lower plane seen past a table's edge (the floor) never hides the table, so among
    // planes with comparable support under the view's centre the highest is the table.
    candidates
        .into_iter()
        .filter(|p| p.central > 0 && 2 * p.central >= strongest)
        .max_by(|a, b| a.fit.plane.offset.total_cmp(&b.fit.plane.offset))
        .map(|p| p.fit)
        .ok_or((most_inliers, n))
}

/// Area the plane's inliers cover, m^2: distinct voxel-sized cells of their (x, y). A
/// plane's count of voxels would also count a thin wall band and voxel layers twice.
fn inlier_area(voxels: &VoxelCloud, thresholds: &[f64], plane: &Plane, cell: f64) -> f64 {
    let inv = 1.0 / cell;
    let mut keys: Vec<u64> = voxels
        .points
        .iter()
        .zip(thresholds)
        .filter(|(p, t)| plane.height(p).abs() < **t)
        .map(|(p, _)| crate::point_cloud::cell_key(floor_i64(p.x * inv), floor_i64(p.y * inv), 0))
        .collect();
    keys.sort_unstable();
    keys.dedup();
    keys.len() as f64 * cell * cell
}

/// Most planes considered as the table.
const MAX_PLANE_CANDIDATES: usize = 3;

/// The best-supported near-horizontal plane through the voxels `free`, refitted.
fn ransac_plane(
    voxels: &VoxelCloud,
    thresholds: &[f64],
    free: &[usize],
    config: &PerceptionConfig,
    rng: &mut ChaCha8Rng,
) -> Option<PlaneFit> {
    let n = free.len();
    if n < 3 {
        return None;
    }
    // Hypotheses are scored on an even subset; the refit uses every free voxel.
    let step = (n / 2000).max(1);
    let min_up = config.plane_max_tilt.cos();
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..config.plane_iterations {
        let a = voxels.points[free[rng.random_range(0..n)]];
        let b = voxels.points[free[rng.random_range(0..n)]];
        let c = voxels.points[free[rng.random_range(0..n)]];
        let cross = (b - a).cross(&(c - a));
        let norm = cross.norm();
        if norm < 1e-6 {
            continue;
        }
        let mut normal = cross / norm;
        if normal.z < 0.0 {
            normal = -normal;
        }
        if normal.z < min_up {
            continue;
        }
        let plane = Plane {
            normal,
            offset: normal.dot(&a.coords),
        };
        let score = free
            .iter()
            .step_by(step)
            .filter(|&&i| plane.height(&voxels.points[i]).abs() < thresholds[i])
            .count();
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, plane));
        }
    }
    let (_, mut plane) = best?;
    let mut inliers = 0;
    let mut rms = 0.0;
    for _ in 0..3 {
        let Some((refit, count, err)) = refit_plane(voxels, thresholds, free, &plane) else {
            break;
        };
        plane = refit;
        inliers = count;
        rms = err;
    }
    Some(PlaneFit {
        plane,
        inliers,
        rms,
    })
}

/// Least-squares plane (smallest principal axis) through the inliers of `plane`.
fn refit_plane(
    voxels: &VoxelCloud,
    thresholds: &[f64],
    free: &[usize],
    plane: &Plane,
) -> Option<(Plane, usize, f64)> {
    let mut count = 0usize;
    let mut sum = Vector3::zeros();
    let members = || free.iter().map(|&i| (&voxels.points[i], thresholds[i]));
    for (p, t) in members() {
        if plane.height(p).abs() < t {
            count += 1;
            sum += p.coords;
        }
    }
    if count < 3 {
        return None;
    }
    let mean = sum / count as f64;
    let mut cov = Matrix3::zeros();
    for (p, t) in members() {
        if plane.height(p).abs() < t {
            let d = p.coords - mean;
            cov += d * d.transpose();
        }
    }
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let mut normal: Vector3<f64> = eig.eigenvectors.column(k).into_owned().normalize();
    if normal.z < 0.0 {
        normal = -normal;
    }
    let refit = Plane {
        normal,
        offset: normal.dot(&mean),
    };
    let rms = (eig.eigenvalues[k].max(0.0) / count as f64).sqrt();
    Some((refit, count, rms))
}
