//! A sphere of known radius found in a point cloud: seeded RANSAC over four-point spheres
//! (of about the right radius; the three points after the first drawn from within a
//! diameter of it, so that a sphere that is a few per cent of a cloud is still drawn), then Gauss-Newton on the geometric distances of the inliers
//! with the radius fixed, and once more with it free, as a check of the target's size.
//!
//! This is the detector of the depth-only hand-eye calibration (`orl calibrate hand-eye`):
//! the cloud is what lies above the table in one frame, in the camera's optical frame, and
//! the centre goes to `orl_calibration::solve_sphere`.

use std::collections::HashMap;

use nalgebra::{Matrix3, Matrix4, Point3, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of [`fit_sphere`].
#[derive(Debug, Clone, PartialEq)]
pub struct SphereFitConfig {
    /// The target's radius, m.
    pub radius: f64,
    /// Candidate spheres whose radius differs from `radius` by more than this share are not
    /// scored; the free refit must come within it too.
    pub radius_tolerance: f64,
    /// Largest distance of an inlier from the sphere's surface, m.
    pub inlier_threshold: f64,
    /// RANSAC hypotheses.
    pub iterations: usize,
    /// Fewest inliers of an accepted sphere.
    pub min_inliers: usize,
    /// Hypotheses are scored on at most this many points (evenly taken); the refit uses all.
    pub score_points: usize,
    pub seed: u64,
}

impl SphereFitConfig {
    /// Defaults for the D435 at 0.3 to 0.6 m from a sphere of `radius`.
    pub fn new(radius: f64) -> Self {
        Self {
            radius,
            radius_tolerance: 0.15,
            inlier_threshold: 0.003,
            iterations: 400,
            min_inliers: 300,
            score_points: 3000,
            seed: 0x5fe1e,
        }
    }
}

/// A fitted sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereFit {
    /// Centre, in the cloud's frame, m (radius fixed at the configured one).
    pub centre: Point3<f64>,
    /// The radius of a fit with the radius free, m: a check of the target and the camera.
    pub free_radius: f64,
    /// Inliers of the final fit.
    pub inliers: usize,
    /// RMS distance of the inliers to the surface, m.
    pub rms: f64,
}

/// Why no sphere was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SphereFitError {
    #[error("radius {radius} m: must be a positive number")]
    BadRadius { radius: f64 },
    #[error("{points} points: too few for a sphere of at least {need} inliers")]
    TooFewPoints { points: usize, need: usize },
    #[error(
        "no sphere of radius {radius_mm:.1} mm (±{tolerance_pct:.0} %) with {need} inliers among \
         {points} points (best: {best} inliers)"
    )]
    NotFound {
        radius_mm: f64,
        tolerance_pct: f64,
        points: usize,
        need: usize,
        best: usize,
    },
    #[error(
        "the sphere's points fit a radius of {free_mm:.1} mm, not {radius_mm:.1} mm: another \
         target, or the depth scale is off"
    )]
    WrongRadius { free_mm: f64, radius_mm: f64 },
}

/// The sphere through four points (`None` when they are nearly coplanar).
fn sphere_through(p: [&Point3<f64>; 4]) -> Option<(Point3<f64>, f64)> {
    // |x|² + a·x + d = 0 for each point: three equations after subtracting the first.
    let (p0, s0) = (p[0].coords, p[0].coords.norm_squared());
    let mut m = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (row, q) in p[1..].iter().enumerate() {
        let d = q.coords - p0;
        m.set_row(row, &(2.0 * d).transpose());
        b[row] = q.coords.norm_squared() - s0;
    }
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    let c = m.try_inverse()? * b;
    Some((Point3::from(c), (p0 - c).norm()))
}

/// Gauss-Newton on `Σ (|p - c| - r)²`; `radius: Some` keeps it fixed.
fn refine(
    points: &[Point3<f64>],
    start: Point3<f64>,
    radius: Option<f64>,
    start_radius: f64,
) -> (Point3<f64>, f64) {
    let (mut c, mut r) = (start.coords, radius.unwrap_or(start_radius));
    for _ in 0..20 {
        let mut jtj = Matrix4::zeros();
        let mut jtr = Vector4::zeros();
        for p in points {
            let d = p.coords - c;
            let n = d.norm().max(1e-12);
            // Residual n - r; its gradient in (c, r) is (-d/n, -1).
            let j = Vector4::new(-d.x / n, -d.y / n, -d.z / n, -1.0);
            let res = n - r;
            jtj += j * j.transpose();
            jtr += j * res;
        }
        if radius.is_some() {
            // Centre only: the radius row and column drop out.
            let a = jtj.fixed_view::<3, 3>(0, 0).into_owned();
            let g = jtr.fixed_rows::<3>(0).into_owned();
            let Some(step) = a.try_inverse().map(|inv| -(inv * g)) else {
                break;
            };
            c += step;
            if step.norm() < 1e-9 {
                break;
            }
        } else {
            let Some(step) = jtj.try_inverse().map(|inv| -(inv * jtr)) else {
                break;
            };
            c += step.fixed_rows::<3>(0);
            r += step[3];
            if step.norm() < 1e-9 {
                break;
            }
        }
    }
    (Point3::from(c), r)
}

/// Points binned in cubes of one diameter: the points within a diameter of one lie in its
/// cube and the 26 around it.
struct Grid {
    cell: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl Grid {
    fn key(&self, p: &Point3<f64>) -> [i64; 3] {
        [0, 1, 2].map(|k| (p[k] / self.cell).floor() as i64)
    }

    fn new(points: &[Point3<f64>], cell: f64) -> Self {
        let mut grid = Self {
            cell,
            cells: HashMap::new(),
        };
        for (i, p) in points.iter().enumerate() {
            let key = grid.key(p);
            grid.cells.entry(key).or_default().push(i);
        }
        grid
    }

    /// The points within one cell size of point `i` (itself left out), into `out`.
    fn neighbours(&self, points: &[Point3<f64>], i: usize, out: &mut Vec<usize>) {
        out.clear();
        let p = &points[i];
        let [x, y, z] = self.key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = self.cells.get(&[x + dx, y + dy, z + dz]) else {
                        continue;
                    };
                    out.extend(list.iter().copied().filter(|&j| {
                        j != i && (points[j] - p).norm_squared() <= self.cell * self.cell
                    }));
                }
            }
        }
    }
}

fn inliers_of(points: &[Point3<f64>], c: &Point3<f64>, r: f64, threshold: f64) -> Vec<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| ((*p - c).norm() - r).abs() < threshold)
        .map(|(i, _)| i)
        .collect()
}

/// Finds the sphere of `config.radius` among `points` (one frame's points above the table,
/// in any frame); deterministic for the seed.
pub fn fit_sphere(
    points: &[Point3<f64>],
    config: &SphereFitConfig,
) -> Result<SphereFit, SphereFitError> {
    let radius = config.radius;
    if !(radius.is_finite() && radius > 0.0) {
        return Err(SphereFitError::BadRadius { radius });
    }
    let need = config.min_inliers.max(4);
    if points.len() < need {
        return Err(SphereFitError::TooFewPoints {
            points: points.len(),
            need,
        });
    }
    let stride = points.len().div_ceil(config.score_points.max(4));
    let scored: Vec<Point3<f64>> = points.iter().step_by(stride).copied().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let grid = Grid::new(points, 2.0 * radius);
    let mut near = Vec::new();
    let mut best: Option<(usize, Point3<f64>)> = None;
    for _ in 0..config.iterations {
        let first = rng.random_range(0..points.len());
        grid.neighbours(points, first, &mut near);
        if near.len() < 4 {
            continue;
        }
        let pick = [
            &points[first],
            &points[near[rng.random_range(0..near.len())]],
            &points[near[rng.random_range(0..near.len())]],
            &points[near[rng.random_range(0..near.len())]],
        ];
        let Some((c, r)) = sphere_through(pick) else {
            continue;
        };
        if (r - radius).abs() > config.radius_tolerance * radius {
            continue;
        }
        // Scored at the configured radius: a hypothesis near the right centre scores well
        // even where its own radius is a little off.
        let count = scored
            .iter()
            .filter(|p| ((*p - c).norm() - radius).abs() < config.inlier_threshold)
            .count();
        if best.is_none_or(|(n, _)| count > n) {
            best = Some((count, c));
        }
    }
    let scale = points.len() as f64 / scored.len() as f64;
    let (best_count, mut centre) = best.unwrap_or((0, Point3::origin()));
    if ((best_count as f64 * scale) as usize) < need {
        return Err(SphereFitError::NotFound {
            radius_mm: radius * 1e3,
            tolerance_pct: config.radius_tolerance * 100.0,
            points: points.len(),
            need,
            best: (best_count as f64 * scale) as usize,
        });
    }
    // Inliers of the hypothesis, refit, inliers again: the refit centre gathers the points
    // the hypothesis's small error had left just outside.
    let mut inliers = Vec::new();
    for _ in 0..3 {
        inliers = inliers_of(points, &centre, radius, config.inlier_threshold);
        let chosen: Vec<Point3<f64>> = inliers.iter().map(|&i| points[i]).collect();
        centre = refine(&chosen, centre, Some(radius), radius).0;
    }
    let chosen: Vec<Point3<f64>> = inliers.iter().map(|&i| points[i]).collect();
    if chosen.len() < need {
        return Err(SphereFitError::NotFound {
            radius_mm: radius * 1e3,
            tolerance_pct: config.radius_tolerance * 100.0,
            points: points.len(),
            need,
            best: chosen.len(),
        });
    }
    let (_, free_radius) = refine(&chosen, centre, None, radius);
    if (free_radius - radius).abs() > config.radius_tolerance * radius {
        return Err(SphereFitError::WrongRadius {
            free_mm: free_radius * 1e3,
            radius_mm: radius * 1e3,
        });
    }
    let rms = (chosen
        .iter()
        .map(|p| ((p - centre).norm() - radius).powi(2))
        .sum::<f64>()
        / chosen.len() as f64)
        .sqrt();
    Ok(SphereFit {
        centre,
        free_radius,
        inliers: chosen.len(),
        rms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, Normal};

    /// The cap of a sphere a camera at the origin sees (points facing it), with noise along
    /// the line of sight, and clutter: a plane patch and scattered points.
    fn cap_with_clutter(centre: Point3<f64>, radius: f64, sigma: f64) -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, sigma).unwrap();
        let mut out = Vec::new();
        for i in 0..60 {
            for j in 0..120 {
                let theta = std::f64::consts::PI * (i as f64 + 0.5) / 60.0;
                let phi = 2.0 * std::f64::consts::PI * j as f64 / 120.0;
                let n = Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                );
                let p = centre + n * radius;
                // Seen: the surface faces the camera at the origin.
                if n.dot(&p.coords) < -0.05 * p.coords.norm() {
                    let along = p.coords.normalize();
                    out.push(p + along * noise.sample(&mut rng));
                }
            }
        }
        for k in 0..1500 {
            let (x, y) = (
                -0.2 + 0.4 * (k % 40) as f64 / 40.0,
                -0.1 + 0.2 * (k / 40) as f64 / 38.0,
            );
            out.push(Point3::new(x, y, 0.6 + noise.sample(&mut rng)));
        }
        for _ in 0..300 {
            out.push(Point3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.2..0.7),
            ));
        }
        out
    }

    #[test]
    fn the_centre_of_a_noisy_cap_among_clutter_is_found_to_a_tenth_of_a_millimetre() {
        let centre = Point3::new(0.03, -0.02, 0.42);
        let points = cap_with_clutter(centre, 0.05, 0.0006);
        let fit = fit_sphere(&points, &SphereFitConfig::new(0.05)).unwrap();
        let err = (fit.centre - centre).norm();
        assert!(err < 1e-4, "centre off by {:.3} mm", err * 1e3);
        assert!((fit.free_radius - 0.05).abs() < 1e-3, "{fit:?}");
        assert!(fit.rms < 0.001, "{fit:?}");
        // Same points, same answer.
        assert_eq!(
            fit,
            fit_sphere(&points, &SphereFitConfig::new(0.05)).unwrap()
        );
    }

    #[test]
    fn a_sphere_of_another_size_or_none_at_all_is_refused_with_the_reason() {
        let points = cap_with_clutter(Point3::new(0.0, 0.0, 0.4), 0.05, 0.0003);
        let err = fit_sphere(&points, &SphereFitConfig::new(0.03)).unwrap_err();
        assert!(
            matches!(
                err,
                SphereFitError::NotFound { .. } | SphereFitError::WrongRadius { .. }
            ),
            "{err}"
        );
        let plane: Vec<Point3<f64>> = (0..2000)
            .map(|k| Point3::new((k % 50) as f64 * 0.004, (k / 50) as f64 * 0.004, 0.5))
            .collect();
        let err = fit_sphere(&plane, &SphereFitConfig::new(0.05)).unwrap_err();
        assert!(
            err.to_string().contains("no sphere of radius 50.0 mm"),
            "{err}"
        );
        let err = fit_sphere(&plane[..10], &SphereFitConfig::new(0.05)).unwrap_err();
        assert!(matches!(err, SphereFitError::TooFewPoints { .. }), "{err}");
        let err = fit_sphere(&plane, &SphereFitConfig::new(-1.0)).unwrap_err();
        assert!(matches!(err, SphereFitError::BadRadius { .. }), "{err}");
    }
}
