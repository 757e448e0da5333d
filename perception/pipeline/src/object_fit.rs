//! One cluster of above-table points to an object: footprint hull, box or cylinder with pose
//! and size, 3-D convex hull (parry3d) bounded in vertex count, and a confidence.

use nalgebra::{
    Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};
use parry3d::math::Vector as ParryVector;
use parry3d::transformation::try_convex_hull;

use crate::config::PerceptionConfig;
use crate::footprint::{
    Circle, Rectangle, convex_hull_2d_binned, decimate_polygon, fit_circle, min_area_rectangle,
    polygon_area, rms, sample_perimeter,
};
use crate::point_cloud::PointCloud;
use crate::scene_estimate::{ObjectEstimate, ShapeClass};
use crate::table_edges::PlaneFrame;

/// Spacing of the outline samples the primitives are scored on, m.
const OUTLINE_SPACING: f64 = 0.002;
/// Column width of the binned footprint hull, m.
const HULL_BIN: f64 = 0.0005;
/// Points above the highest percentile minus this are the object's top face, m.
pub(crate) const TOP_BAND: f64 = 0.004;
/// Cell of the grid on which the top face's area is measured, m (at least 1.5 pixel
/// footprints, so that the pixel lattice leaves no empty cells on a face).
const TOP_CELL: f64 = 0.002;
/// Most points the 3-D hull is computed from.
const HULL_INPUT_POINTS: usize = 3000;

/// Vertices and counter-clockwise triangles of a convex hull.
type HullMesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// Why a cluster is not reported as an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Rejection {
    TooTall(f64),
    TooWide(f64),
    TooThin(f64),
    NoTopFace(f64),
    PoorFit(f64),
    Degenerate,
}

/// Fits one cluster (indices into `cloud`) whose heights above the plane are `heights`.
pub(crate) fn fit_object(
    cloud: &PointCloud,
    heights: &[f32],
    cluster: &[u32],
    frame: &PlaneFrame,
    image_size: (u32, u32),
    pixel_footprint: f64,
    config: &PerceptionConfig,
) -> Result<ObjectEstimate, Rejection> {
    let mut flat: Vec<Point2<f64>> = Vec::with_capacity(cluster.len());
    let mut hs: Vec<f32> = Vec::with_capacity(cluster.len());
    let (w, h) = image_size;
    let m = config.border_margin_px;
    let mut truncated = false;
    for &i in cluster {
        let i = i as usize;
        flat.push(frame.in_plane(&cloud.points[i]));
        hs.push(heights[i]);
        let [u, v] = cloud.pixels[i].map(u32::from);
        truncated |= u < m || v < m || u + m >= w || v + m >= h;
    }
    // Height: median of the top face (the band under a high percentile, so single noisy
    // points neither raise nor lower it).
    let rank = (hs.len() - 1) * 99 / 100;
    let p99 = f64::from(*hs.select_nth_unstable_by(rank, f32::total_cmp).1);
    if p99 > config.object_max_height {
        return Err(Rejection::TooTall(p99));
    }
    let top_floor = (p99 - TOP_BAND) as f32;
    let mut top: Vec<f32> = hs.iter().copied().filter(|&z| z > top_floor).collect();
    let mid = top.len() / 2;
    let height = f64::from(*top.select_nth_unstable_by(mid, f32::total_cmp).1);

    let hull = convex_hull_2d_binned(&flat, HULL_BIN);
    if hull.len() < 3 {
        return Err(Rejection::Degenerate);
    }
    // The camera looks down on whatever rests on the table, so an object shows its top face
    // over most of its footprint. A surface seen from the side (a neighbouring table's wall or
    // corner standing at this table's edge, cut off by the image border below the height
    // limit) has only a line of points at its highest level.
    let top_points = cluster
        .iter()
        .zip(&flat)
        .filter(|&(&i, _)| heights[i as usize] > top_floor)
        .map(|(_, q)| *q);
    let coverage = area_covered(top_points, &hull, TOP_CELL.max(1.5 * pixel_footprint))
        / polygon_area(&hull).max(1e-9);
    if coverage < config.object_min_top_coverage {
        return Err(Rejection::NoTopFace(coverage));
    }
    let outline = sample_perimeter(&hull, OUTLINE_SPACING);
    let rect = min_area_rectangle(&hull).ok_or(Rejection::Degenerate)?;
    let extent = 2.0 * rect.half_extents.max();
    if extent > config.object_max_extent {
        return Err(Rejection::TooWide(extent));
    }
    let width = 2.0 * rect.half_extents.min();
    if width < config.object_min_width {
        return Err(Rejection::TooThin(width));
    }
    let circle = fit_circle(&outline);
    // The hull of sampled points lies inside the true outline by about half a pixel's
    // footprint on the table: grow the fitted primitives by that.
    let grow = 0.5 * pixel_footprint;
    let rect_residual = rms(&outline, |p| rect.outline_distance(p));
    let circle_residual = circle.map_or(f64::INFINITY, |c: Circle| {
        rms(&outline, |p| ((p - c.center).norm() - c.radius).abs())
    });
    let (class, center, angle, half_xy, residual) = match circle {
        Some(c) if circle_residual < rect_residual => (
            ShapeClass::Cylinder,
            c.center,
            0.0,
            Vector2::repeat(c.radius + grow),
            circle_residual,
        ),
        _ => {
            let Rectangle {
                center,
                angle,
                half_extents,
            } = rect;
            // Convention: x is the longer side, angle in (-pi/2, pi/2].
            let (mut angle, he) = if half_extents.x >= half_extents.y {
                (angle, half_extents)
            } else {
                (
                    angle + std::f64::consts::FRAC_PI_2,
                    Vector2::new(half_extents.y, half_extents.x),
                )
            };
            angle = wrap_half_turn(angle);
            (
                ShapeClass::Box,
                center,
                angle,
                he.add_scalar(grow),
                rect_residual,
            )
        }
    };

    let x_axis = frame.u * angle.cos() + frame.v * angle.sin();
    let z_axis = frame.normal;
    let y_axis = z_axis.cross(&x_axis);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x_axis, y_axis, z_axis]),
    ));
    let centre = frame.lift(&center, 0.5 * height);
    let pose = Isometry3::from_parts(Translation3::from(centre.coords), rotation);

    let footprint_2d = decimate_polygon(&hull, orl_messages::scene::HULL_MAX_VERTICES);
    let footprint = footprint_2d
        .iter()
        .map(|q| frame.lift(q, 0.0).xy())
        .collect();
    let (hull_vertices, hull_triangles) = object_hull(
        cloud,
        cluster,
        &footprint_2d,
        frame,
        &centre,
        config.hull_max_vertices,
    )?;

    let support = 1.0 - (-(cluster.len() as f64) / (4.0 * config.cluster_min_points as f64)).exp();
    let fit = (-(residual / 0.004).powi(2)).exp();
    let confidence = support * fit * if truncated { 0.3 } else { 1.0 };
    if confidence < config.object_min_confidence {
        return Err(Rejection::PoorFit(confidence));
    }
    Ok(ObjectEstimate {
        id: 0,
        class,
        pose,
        half_extents: Vector3::new(half_xy.x, half_xy.y, 0.5 * height),
        confidence,
        fit_residual: residual,
        footprint,
        hull_vertices,
        hull_triangles,
        point_count: cluster.len(),
        truncated,
        nearest_edge: None,
    })
}

/// Area of the `cell`-sized grid cells that hold at least one of `points`, m^2; `hull` bounds
/// the points (a bitmap over its box costs less than hashing every point).
fn area_covered(points: impl Iterator<Item = Point2<f64>>, hull: &[Point2<f64>], cell: f64) -> f64 {
    let (mut lo, mut hi) = (hull[0], hull[0]);
    for q in hull {
        lo = lo.inf(q);
        hi = hi.sup(q);
    }
    let inv = 1.0 / cell;
    let nx = ((hi.x - lo.x) * inv) as usize + 1;
    let ny = ((hi.y - lo.y) * inv) as usize + 1;
    let mut occupied = vec![false; nx * ny];
    let mut count = 0usize;
    for q in points {
        let ix = (((q.x - lo.x) * inv) as usize).min(nx - 1);
        let iy = (((q.y - lo.y) * inv) as usize).min(ny - 1);
        let slot = &mut occupied[iy * nx + ix];
        count += usize::from(!*slot);
        *slot = true;
    }
    count as f64 * cell * cell
}

fn wrap_half_turn(mut a: f64) -> f64 {
    use std::f64::consts::PI;
    while a > 0.5 * PI {
        a -= PI;
    }
    while a <= -0.5 * PI {
        a += PI;
    }
    a
}

/// Convex hull of (a subsample of) the cluster's points plus the footprint on the plane, with
/// at most `max_vertices` vertices. parry works in f32: coordinates are taken relative to the
/// object's centre so they keep sub-micrometre precision.
fn object_hull(
    cloud: &PointCloud,
    cluster: &[u32],
    footprint: &[Point2<f64>],
    frame: &PlaneFrame,
    centre: &Point3<f64>,
    max_vertices: usize,
) -> Result<HullMesh, Rejection> {
    let step = cluster.len().div_ceil(HULL_INPUT_POINTS).max(1);
    let to_local = |p: &Point3<f64>| {
        let d = p - centre;
        ParryVector::new(d.x as f32, d.y as f32, d.z as f32)
    };
    let mut input: Vec<ParryVector> = cluster
        .iter()
        .step_by(step)
        .map(|&i| to_local(&cloud.points[i as usize]))
        .collect();
    input.extend(footprint.iter().map(|q| to_local(&frame.lift(q, 0.0))));
    let (mut vertices, mut triangles) =
        try_convex_hull(&input).map_err(|_| Rejection::Degenerate)?;
    if vertices.len() > max_vertices {
        let keep = farthest_point_subset(&vertices, max_vertices);
        (vertices, triangles) = try_convex_hull(&keep).map_err(|_| Rejection::Degenerate)?;
    }
    let vertices = vertices
        .iter()
        .map(|v| centre + Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z)))
        .collect();
    Ok((vertices, triangles))
}

/// `k` points spread over the set by farthest-point sampling (greedy k-centre): the hull of
/// the subset keeps the shape's extremes.
fn farthest_point_subset(points: &[ParryVector], k: usize) -> Vec<ParryVector> {
    let mut chosen = Vec::with_capacity(k);
    let mut dist = vec![f32::INFINITY; points.len()];
    // Start from the point farthest from the centroid: always a hull extreme.
    let mean = points.iter().fold(ParryVector::ZERO, |s, p| s + *p) / points.len() as f32;
    let mut next = (0..points.len())
        .max_by(|&a, &b| {
            (points[a] - mean)
                .length_squared()
                .total_cmp(&(points[b] - mean).length_squared())
        })
        .unwrap_or(0);
    for _ in 0..k.min(points.len()) {
        chosen.push(points[next]);
        let c = points[next];
        let mut far = (0, -1.0f32);
        for (i, p) in points.iter().enumerate() {
            dist[i] = dist[i].min((*p - c).length_squared());
            if dist[i] > far.1 {
                far = (i, dist[i]);
            }
        }
        next = far.0;
    }
    chosen
}
