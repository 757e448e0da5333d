//! The whole frame-to-scene pipeline, with its buffers kept between frames.

use nalgebra::{Point2, Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::PerceptionConfig;
use crate::depth_view::DepthView;
use crate::edge_refine::refine_edge;
use crate::error::PerceptionError;
use crate::footprint_split::{split_at_necks, split_by_top_faces};
use crate::object_clusters::euclidean_clusters;
use crate::object_fit::{Rejection, TOP_BAND, fit_object};
use crate::point_cloud::{PointCloud, VoxelCloud};
use crate::scene_estimate::{ObjectEstimate, SceneEstimate, TableEdge, TablePlane};
use crate::table_edges::{PlaneFrame, TableOutline, fit_edge_lines};
use crate::table_plane::{Plane, fit_table_plane};

/// Turns depth views into scene estimates. Owns its scratch buffers, so a steady stream of
/// frames reuses their allocations.
#[derive(Debug)]
pub struct Perception {
    config: PerceptionConfig,
    cloud: PointCloud,
    voxels: VoxelCloud,
    heights: Vec<f32>,
    table_points: Vec<Point2<f64>>,
    above: Vec<u32>,
    outline: TableOutline,
    plane: Option<Plane>,
}

impl Perception {
    pub fn new(config: PerceptionConfig) -> Result<Self, PerceptionError> {
        config.validate()?;
        Ok(Self {
            config,
            cloud: PointCloud::default(),
            voxels: VoxelCloud::default(),
            heights: Vec::new(),
            table_points: Vec::new(),
            above: Vec::new(),
            outline: TableOutline::default(),
            plane: None,
        })
    }

    pub fn config(&self) -> &PerceptionConfig {
        &self.config
    }

    /// Refuses a frame captured more than `max_frame_age_ns` before `now_ns`, or later than
    /// `now_ns` beyond the clock tolerance.
    pub fn check_frame_age(&self, view: &DepthView, now_ns: u64) -> Result<(), PerceptionError> {
        let t = view.capture_time_ns;
        if t > now_ns {
            let ahead_ns = t - now_ns;
            if ahead_ns > self.config.future_tolerance_ns {
                return Err(PerceptionError::FrameFromFuture {
                    sequence: view.sequence,
                    capture_time_ns: t,
                    now_ns,
                    ahead_ns,
                });
            }
            return Ok(());
        }
        let age_ns = now_ns - t;
        if age_ns > self.config.max_frame_age_ns {
            return Err(PerceptionError::StaleFrame {
                sequence: view.sequence,
                capture_time_ns: t,
                now_ns,
                age_ns,
                max_age_ns: self.config.max_frame_age_ns,
            });
        }
        Ok(())
    }

    /// Plane, edges and objects of one frame. `now_ns` is the same clock as the frame's
    /// capture time; a frame too old (or from the future) is refused before any work.
    pub fn process(
        &mut self,
        view: &DepthView,
        now_ns: u64,
    ) -> Result<SceneEstimate, PerceptionError> {
        self.check_frame_age(view, now_ns)?;
        let cfg = &self.config;
        let fx = view.intrinsics.fx;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        self.plane = None;

        self.voxels
            .fill(view, cfg.voxel_size, cfg.voxel_pixel_stride);
        let fit =
            fit_table_plane(&self.voxels, fx, cfg, &mut rng).map_err(|(inliers, points)| {
                PerceptionError::NoTablePlane {
                    sequence: view.sequence,
                    inliers,
                    points,
                    min_inliers: cfg.plane_min_inliers,
                }
            })?;
        let plane = fit.plane;
        self.plane = Some(plane);
        let frame = PlaneFrame::new(&plane);

        // Every pixel: table inlier, object candidate, or neither. Only candidates are kept
        // as 3-D points; the full cloud is never stored (it would cost more memory traffic
        // than the rest of the frame).
        classify_pixels(
            view,
            &plane,
            &frame,
            cfg,
            &mut self.cloud,
            &mut self.heights,
            &mut self.table_points,
        );
        self.above.clear();
        self.above.extend(0..self.cloud.len() as u32);

        self.outline.build(&self.table_points, &frame, view, cfg);
        let mut lines = fit_edge_lines(&self.outline.edge_points, self.outline.cell, cfg, &mut rng);
        if let Some(centre) = self.outline.table_centre() {
            for line in &mut lines {
                if let Some(refined) = refine_edge(line, &centre, &plane, &frame, view, cfg) {
                    *line = refined;
                }
            }
        }
        let edges: Vec<TableEdge> = lines
            .iter()
            .map(|l| TableEdge {
                start: frame.lift(&l.start, 0.0),
                end: frame.lift(&l.end, 0.0),
                support: l.support,
                rms: l.rms,
            })
            .collect();

        let clusters = euclidean_clusters(&self.cloud.points, &self.above, cfg.cluster_cell);
        let fitter = ClusterFitter {
            cloud: &self.cloud,
            heights: &self.heights,
            frame: &frame,
            image_size: (view.width, view.height),
            fx,
            config: cfg,
        };
        let mut objects = Vec::new();
        for cluster in clusters
            .iter()
            .take_while(|c| c.len() >= cfg.cluster_min_points)
        {
            fitter.fit_or_split(cluster, MAX_SPLIT_DEPTH, &mut objects);
        }
        for object in &mut objects {
            let centre: Point3<f64> = object.pose.translation.vector.into();
            let base = centre - plane.normal * object.half_extents.z;
            object.nearest_edge = edges
                .iter()
                .enumerate()
                .map(|(k, e)| (k, e.distance_to(&base)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
        }

        Ok(SceneEstimate {
            capture_time_ns: view.capture_time_ns,
            sequence: view.sequence,
            plane: TablePlane {
                normal: plane.normal,
                offset: plane.offset,
                inliers: fit.inliers,
                rms: fit.rms,
            },
            edges,
            objects,
        })
    }

    /// The pixels of the last processed frame above the table, as base-frame points.
    pub fn last_cloud(&self) -> &PointCloud {
        &self.cloud
    }

    /// Number of table-outline border cells of the last frame that were refused as edges
    /// because the view or an occluder, not the table, ended the table there.
    pub fn last_cut_border_cells(&self) -> usize {
        self.outline.cut_cells
    }
}

/// Clusters are split at most this many times over (three objects in a row need two).
const MAX_SPLIT_DEPTH: u32 = 2;

/// Fits clusters of one frame, splitting those that hold several touching objects.
struct ClusterFitter<'a> {
    cloud: &'a PointCloud,
    heights: &'a [f32],
    frame: &'a PlaneFrame,
    image_size: (u32, u32),
    fx: f64,
    config: &'a PerceptionConfig,
}

impl ClusterFitter<'_> {
    /// Fits `cluster` as one object; when no primitive explains it (a poor fit, or too wide
    /// for one object) and its footprint has necks, fits each part instead.
    fn fit_or_split(&self, cluster: &[u32], depth: u32, out: &mut Vec<ObjectEstimate>) {
        let cfg = self.config;
        let mean_depth = cluster
            .iter()
            .map(|&i| f64::from(self.cloud.depths[i as usize]))
            .sum::<f64>()
            / cluster.len() as f64;
        let pixel_footprint = mean_depth / self.fx;
        let fitted = fit_object(
            self.cloud,
            self.heights,
            cluster,
            self.frame,
            self.image_size,
            pixel_footprint,
            cfg,
        );
        // Touching objects show as a poor fit, a footprint too wide for one object, or (of
        // different heights) a top face that covers only part of it. Walls, tall things and
        // slivers are not made of touching objects.
        let (by_necks, by_top_faces) = match &fitted {
            Ok(o) => (o.fit_residual > cfg.split_min_residual, false),
            Err(Rejection::PoorFit(_) | Rejection::TooWide(_)) => (true, true),
            // A wall seen from the side has no top face either, and never a neck-free
            // raised patch that is a face: only this split is tried on it.
            Err(Rejection::NoTopFace(_)) => (false, true),
            Err(_) => (false, false),
        };
        if (by_necks || by_top_faces) && depth > 0 {
            let flat: Vec<Point2<f64>> = cluster
                .iter()
                .map(|&i| self.frame.in_plane(&self.cloud.points[i as usize]))
                .collect();
            let cell = SPLIT_CELL.max(2.0 * pixel_footprint);
            let mut parts = Vec::new();
            if by_necks {
                parts = split_at_necks(
                    &flat,
                    cell,
                    cfg.split_min_persistence,
                    0.5 * cfg.object_min_width,
                );
            }
            if parts.len() < 2 && by_top_faces {
                let heights: Vec<f32> = cluster.iter().map(|&i| self.heights[i as usize]).collect();
                parts = split_by_top_faces(
                    &flat,
                    &heights,
                    TOP_BAND,
                    cell,
                    cfg.object_min_width,
                    // The patch is known to a cell: its walls' points lie within one.
                    cell,
                    cfg.cluster_min_points,
                );
            }
            if parts.len() > 1 {
                for part in parts {
                    let points: Vec<u32> = part.iter().map(|&k| cluster[k as usize]).collect();
                    // A part is clustered again: what the cut left apart from it (a stray
                    // point of the other object's rim) would widen its hull.
                    for piece in euclidean_clusters(&self.cloud.points, &points, cfg.cluster_cell)
                        .iter()
                        .take_while(|c| c.len() >= cfg.cluster_min_points)
                    {
                        self.fit_or_split(piece, depth - 1, out);
                    }
                }
                return;
            }
        }
        match fitted {
            Ok(object) => out.push(object),
            Err(reason) => tracing::debug!(
                points = cluster.len(),
                ?reason,
                "a cluster above the table is not reported as an object"
            ),
        }
    }
}

/// Height band above `object_max_height` kept in the cloud, m.
const TALL_BAND: f64 = 0.02;

/// Grid cell of the neck analysis, m (coarsened to two pixel footprints far away).
const SPLIT_CELL: f64 = 0.003;

/// One pass over the pixels once the plane is known: table inliers go (every
/// `outline_pixel_stride`-th row and column) into `table_points` as plane coordinates, points
/// above the noise-aware object threshold (and below the height limit plus a band) into
/// `above` with their heights.
fn classify_pixels(
    view: &DepthView,
    plane: &Plane,
    frame: &PlaneFrame,
    cfg: &PerceptionConfig,
    above: &mut PointCloud,
    heights: &mut Vec<f32>,
    table_points: &mut Vec<Point2<f64>>,
) {
    above.points.clear();
    above.pixels.clear();
    above.depths.clear();
    above.sampled.clear();
    heights.clear();
    table_points.clear();
    let k = &view.intrinsics;
    let ([r0, r1, r2], t) = view.camera_axes();
    let w = view.width as usize;
    let stride = cfg.outline_pixel_stride;
    let rms_per_z2 = cfg.depth_rms(1.0, k.fx);
    // Height above the plane is affine in the depth along each pixel's ray:
    // h = n.(t + ray z) - d = (n.t - d) + (n.ray) z, and n.ray is affine in u and v.
    let n = plane.normal;
    let h0 = n.dot(&t) - plane.offset;
    let (nu, nv, n1) = (n.dot(&r0) / k.fx, n.dot(&r1) / k.fy, n.dot(&r2));
    let col: Vec<Vector3<f64>> = (0..w).map(|u| r0 * ((u as f64 - k.cx) / k.fx)).collect();
    let col_sampled: Vec<bool> = (0..w).map(|u| u % stride == 0).collect();
    // Points well above the tallest object (a higher table's top, the arm) are never part of
    // one; a band above the limit is kept so that whatever reaches into it is still refused
    // as too tall as a whole.
    let too_tall = cfg.object_max_height + TALL_BAND;
    for (v, row) in view.data.chunks_exact(w).enumerate() {
        let row_sampled = v % stride == 0;
        let row_slope = n1 + nv * (v as f64 - k.cy);
        let row_ray = r1 * ((v as f64 - k.cy) / k.fy) + r2;
        for (u, &raw) in row.iter().enumerate() {
            if raw == 0 {
                continue;
            }
            let z = f64::from(raw) * view.depth_unit;
            let h = h0 + (row_slope + nu * (u as f64 - k.cx)) * z;
            let noise = cfg.noise_sigmas * rms_per_z2 * z * z;
            if h.abs() < cfg.plane_threshold.max(noise) {
                // The outline needs a few inliers per cell, not every pixel.
                if row_sampled && col_sampled[u] {
                    let p = Point3::from(t + (row_ray + col[u]) * z);
                    table_points.push(frame.in_plane(&p));
                }
            } else if h > cfg.object_min_height.max(noise) && h < too_tall {
                above.points.push(Point3::from(t + (row_ray + col[u]) * z));
                above.pixels.push([u as u16, v as u16]);
                above.depths.push(z as f32);
                heights.push(h as f32);
            }
        }
    }
}
