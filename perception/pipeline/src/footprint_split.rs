//! Objects that touch end up in one Euclidean cluster. Seen from above, their joint footprint
//! has a neck where they meet: the distance transform of the footprint has one peak per
//! object, and the peaks are separated by a saddle much lower than either. Peaks whose
//! persistence (peak minus the saddle at which they join a higher peak) exceeds a threshold
//! mark one object each; a marker-controlled watershed on the distance transform then splits
//! the footprint between them, and each point goes with its cell.
//!
//! A single convex object has one peak (a long box a flat ridge whose bumps are a cell or two
//! high), so it is never split.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use nalgebra::Point2;

use crate::footprint::{convex_hull_2d_binned, min_area_rectangle, polygon_area};

/// Distance-transform units per cell (chamfer 3-4 weights).
const UNIT: u32 = 3;
const DIAGONAL: u32 = 4;

/// Splits the points `flat` (plane coordinates of a cluster, one per point) where their
/// footprint has necks. `cell` is the grid size, m; peaks must rise `min_persistence` m above
/// their saddle and lie `min_half_width` m inside the footprint. Returns one list of indices
/// into `flat` per object, or a single list when there is no neck.
pub(crate) fn split_at_necks(
    flat: &[Point2<f64>],
    cell: f64,
    min_persistence: f64,
    min_half_width: f64,
) -> Vec<Vec<u32>> {
    let everything = || vec![(0..flat.len() as u32).collect::<Vec<u32>>()];
    if flat.len() < 2 {
        return everything();
    }
    let grid = Grid::of(flat, cell);
    let Some(grid) = grid else {
        return everything();
    };
    let dist = grid.distance_transform();
    let to_units = |m: f64| (m / cell * f64::from(UNIT)).round() as u32;
    let markers = persistent_peaks(
        &grid,
        &dist,
        to_units(min_persistence),
        to_units(min_half_width),
    );
    if markers.len() < 2 {
        return everything();
    }
    let labels = grid.watershed(&dist, &markers);
    let mut parts: Vec<Vec<u32>> = vec![Vec::new(); markers.len()];
    for (i, q) in flat.iter().enumerate() {
        let label = labels[grid.index_of(q)];
        if label != u32::MAX {
            parts[label as usize].push(i as u32);
        }
    }
    parts.retain(|p| !p.is_empty());
    parts
}

/// Splits a cluster whose highest level covers only part of its footprint: a cup standing
/// against a lower bar has the bar's outline with a small raised patch, no neck between them
/// when both are as wide, and no face that covers the whole. Each connected patch of the top
/// band (heights within `band` of the cluster's 99th percentile) that is a face (at least
/// `min_width` across, filling half its hull) takes the points over its hull grown by
/// `margin` (its walls, seen from above, lie on its outline); the rest is one more part, left
/// to the caller to fit or split again. Returns a single list when there is no such patch or
/// the patches take all but `min_rest` points. `cell` is the grid of the patches, m.
pub(crate) fn split_by_top_faces(
    flat: &[Point2<f64>],
    heights: &[f32],
    band: f64,
    cell: f64,
    min_width: f64,
    margin: f64,
    min_rest: usize,
) -> Vec<Vec<u32>> {
    let everything = || vec![(0..flat.len() as u32).collect::<Vec<u32>>()];
    if flat.len() < 2 {
        return everything();
    }
    let mut sorted = heights.to_vec();
    let rank = (sorted.len() - 1) * 99 / 100;
    let floor = f64::from(*sorted.select_nth_unstable_by(rank, f32::total_cmp).1) - band;
    let top: Vec<Point2<f64>> = flat
        .iter()
        .zip(heights)
        .filter(|&(_, &h)| f64::from(h) > floor)
        .map(|(q, _)| *q)
        .collect();
    let Some(grid) = Grid::of(&top, cell) else {
        return everything();
    };
    let (labels, count) = grid.components();
    let mut patches: Vec<Vec<Point2<f64>>> = vec![Vec::new(); count];
    for q in &top {
        patches[labels[grid.index_of(q)] as usize].push(*q);
    }
    let cell_area = (1.0 / grid.inv_cell).powi(2);
    let mut cells = vec![0usize; count];
    for &l in labels.iter().filter(|&&l| l != u32::MAX) {
        cells[l as usize] += 1;
    }
    let faces: Vec<Vec<Point2<f64>>> = patches
        .iter()
        .zip(&cells)
        .filter_map(|(patch, &n)| {
            let hull = convex_hull_2d_binned(patch, cell);
            let rect = min_area_rectangle(&hull)?;
            let area = polygon_area(&hull);
            (2.0 * rect.half_extents.min() >= min_width && n as f64 * cell_area >= 0.5 * area)
                .then_some(hull)
        })
        .collect();
    if faces.is_empty() {
        return everything();
    }
    let mut parts: Vec<Vec<u32>> = vec![Vec::new(); faces.len() + 1];
    for (i, q) in flat.iter().enumerate() {
        let k = faces
            .iter()
            .position(|hull| within(hull, q, margin))
            .unwrap_or(faces.len());
        parts[k].push(i as u32);
    }
    if parts[faces.len()].len() < min_rest {
        return everything();
    }
    parts.retain(|p| !p.is_empty());
    parts
}

/// Whether `q` lies inside the counter-clockwise convex polygon `hull` grown by `margin`.
fn within(hull: &[Point2<f64>], q: &Point2<f64>, margin: f64) -> bool {
    (0..hull.len()).all(|k| {
        let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
        let edge = b - a;
        let inward = edge.x * (q.y - a.y) - edge.y * (q.x - a.x);
        inward >= -margin * edge.norm()
    })
}

/// Occupancy of the footprint, holes filled, with an empty margin.
struct Grid {
    origin: Point2<f64>,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    inside: Vec<bool>,
}

/// Most cells per side: a footprint is at most `object_max_extent` across, but a cluster
/// that failed for being too wide may be larger; coarser cells keep it bounded.
const MAX_CELLS: usize = 400;

impl Grid {
    fn of(flat: &[Point2<f64>], cell: f64) -> Option<Self> {
        let (mut lo, mut hi) = (flat[0], flat[0]);
        for q in flat {
            lo = lo.inf(q);
            hi = hi.sup(q);
        }
        let span = (hi - lo).max();
        if !span.is_finite() {
            return None;
        }
        let cell = cell.max(span / (MAX_CELLS - 4) as f64);
        // A margin of one and a half cells, so that rounding never puts a point on the border.
        let origin = lo - nalgebra::Vector2::repeat(1.5 * cell);
        let nx = ((hi.x - lo.x) / cell) as usize + 4;
        let ny = ((hi.y - lo.y) / cell) as usize + 4;
        let mut grid = Self {
            origin,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            inside: vec![false; nx * ny],
        };
        for q in flat {
            let i = grid.index_of(q);
            grid.inside[i] = true;
        }
        grid.fill_holes();
        Some(grid)
    }

    #[inline]
    fn index_of(&self, q: &Point2<f64>) -> usize {
        let ix = ((q.x - self.origin.x) * self.inv_cell) as usize;
        let iy = ((q.y - self.origin.y) * self.inv_cell) as usize;
        iy.min(self.ny - 1) * self.nx + ix.min(self.nx - 1)
    }

    /// Empty cells not reachable from the margin (dropped pixels, a shadowed spot) become
    /// footprint: a hole is no neck.
    fn fill_holes(&mut self) {
        let n = self.nx * self.ny;
        let mut outside = vec![false; n];
        let mut stack = vec![0usize];
        outside[0] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = (i % self.nx, i / self.nx);
            let mut visit = |j: usize| {
                if !self.inside[j] && !outside[j] {
                    outside[j] = true;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < self.nx {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - self.nx);
            }
            if y + 1 < self.ny {
                visit(i + self.nx);
            }
        }
        for (inside, out) in self.inside.iter_mut().zip(outside) {
            *inside = !out;
        }
    }

    /// 8-connected parts of the footprint: a label per cell (`u32::MAX` outside) and the
    /// number of parts.
    fn components(&self) -> (Vec<u32>, usize) {
        let mut label = vec![u32::MAX; self.inside.len()];
        let mut count = 0u32;
        let mut stack = Vec::new();
        for start in 0..self.inside.len() {
            if !self.inside[start] || label[start] != u32::MAX {
                continue;
            }
            label[start] = count;
            stack.push(start);
            while let Some(i) = stack.pop() {
                for j in self.neighbours(i) {
                    if self.inside[j] && label[j] == u32::MAX {
                        label[j] = count;
                        stack.push(j);
                    }
                }
            }
            count += 1;
        }
        (label, count as usize)
    }

    /// Chamfer (3-4) distance of each footprint cell to the nearest empty cell, in 1/3 cells.
    fn distance_transform(&self) -> Vec<u32> {
        let (nx, ny) = (self.nx, self.ny);
        let mut d: Vec<u32> = self
            .inside
            .iter()
            .map(|&inside| if inside { u32::MAX / 2 } else { 0 })
            .collect();
        for y in 0..ny {
            for x in 0..nx {
                let i = y * nx + x;
                if d[i] == 0 {
                    continue;
                }
                let mut best = d[i];
                if x > 0 {
                    best = best.min(d[i - 1] + UNIT);
                }
                if y > 0 {
                    best = best.min(d[i - nx] + UNIT);
                    if x > 0 {
                        best = best.min(d[i - nx - 1] + DIAGONAL);
                    }
                    if x + 1 < nx {
                        best = best.min(d[i - nx + 1] + DIAGONAL);
                    }
                }
                d[i] = best;
            }
        }
        for y in (0..ny).rev() {
            for x in (0..nx).rev() {
                let i = y * nx + x;
                if d[i] == 0 {
                    continue;
                }
                let mut best = d[i];
                if x + 1 < nx {
                    best = best.min(d[i + 1] + UNIT);
                }
                if y + 1 < ny {
                    best = best.min(d[i + nx] + UNIT);
                    if x + 1 < nx {
                        best = best.min(d[i + nx + 1] + DIAGONAL);
                    }
                    if x > 0 {
                        best = best.min(d[i + nx - 1] + DIAGONAL);
                    }
                }
                d[i] = best;
            }
        }
        d
    }

    fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let (x, y) = ((i % self.nx) as i64, (i / self.nx) as i64);
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        (-1..=1i64)
            .flat_map(move |dy| (-1..=1i64).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| dx != 0 || dy != 0)
            .filter_map(move |(dx, dy)| {
                let (a, b) = (x + dx, y + dy);
                (a >= 0 && b >= 0 && a < nx && b < ny).then(|| (b * nx + a) as usize)
            })
    }

    /// Labels every footprint cell with the marker whose flood, descending the distance
    /// transform, reaches it first; empty cells get `u32::MAX`.
    fn watershed(&self, dist: &[u32], markers: &[usize]) -> Vec<u32> {
        let mut label = vec![u32::MAX; dist.len()];
        let mut queue = BinaryHeap::new();
        for (k, &m) in markers.iter().enumerate() {
            label[m] = k as u32;
            queue.push((dist[m], Reverse(m)));
        }
        while let Some((_, Reverse(i))) = queue.pop() {
            for j in self.neighbours(i) {
                if self.inside[j] && label[j] == u32::MAX {
                    label[j] = label[i];
                    queue.push((dist[j], Reverse(j)));
                }
            }
        }
        label
    }
}

/// Peak cells of the distance transform that persist: the highest peak of each connected
/// part, and every other peak that rises at least `min_persistence` above the saddle where its
/// region joins a higher one (0-dimensional persistence of the superlevel sets, by union-find
/// in descending order).
fn persistent_peaks(grid: &Grid, dist: &[u32], min_persistence: u32, min_peak: u32) -> Vec<usize> {
    let mut order: Vec<usize> = (0..dist.len()).filter(|&i| grid.inside[i]).collect();
    order.sort_unstable_by_key(|&i| Reverse(dist[i]));
    // Per cell: its component's root; per root: the component's peak cell.
    let mut parent: Vec<u32> = vec![u32::MAX; dist.len()];
    let mut peak: Vec<u32> = vec![u32::MAX; dist.len()];
    let find = |parent: &mut Vec<u32>, mut x: u32| {
        while parent[x as usize] != x {
            let g = parent[parent[x as usize] as usize];
            parent[x as usize] = g;
            x = g;
        }
        x
    };
    let mut markers = Vec::new();
    for &i in &order {
        parent[i] = i as u32;
        peak[i] = i as u32;
        let level = dist[i];
        for j in grid.neighbours(i) {
            if parent[j] == u32::MAX {
                continue;
            }
            let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
            if a == b {
                continue;
            }
            let (pa, pb) = (peak[a as usize] as usize, peak[b as usize] as usize);
            // The elder (higher peak) survives; the younger dies at this level. On a tie the
            // component that was there first (never the cell just added) is the elder.
            let (elder, younger, young_peak) = if dist[pa] > dist[pb] {
                (a, b, pb)
            } else {
                (b, a, pa)
            };
            if dist[young_peak] - level >= min_persistence && dist[young_peak] >= min_peak {
                markers.push(young_peak);
            }
            parent[younger as usize] = elder;
        }
    }
    // Each component left (several when the footprint falls apart at this resolution) has
    // outlived every neighbour: its peak marks an object too.
    for &i in &order {
        if parent[i] == i as u32 && dist[peak[i] as usize] >= min_peak {
            markers.push(peak[i] as usize);
        }
    }
    markers
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(center: (f64, f64), half: f64, angle: f64, step: f64) -> Vec<Point2<f64>> {
        let (s, c) = angle.sin_cos();
        let n = (2.0 * half / step) as i64;
        let mut out = Vec::new();
        for i in 0..=n {
            for j in 0..=n {
                let (x, y) = (-half + i as f64 * step, -half + j as f64 * step);
                out.push(Point2::new(
                    center.0 + c * x - s * y,
                    center.1 + s * x + c * y,
                ));
            }
        }
        out
    }

    #[test]
    fn two_squares_touching_at_corners_split_and_one_bar_does_not() {
        // Two 4 cm cups turned 45 degrees, corner to corner, 1 mm apart.
        let d = 0.02 * 2f64.sqrt() + 0.0005;
        let mut pts = square((0.0, 0.0), 0.02, std::f64::consts::FRAC_PI_4, 0.0012);
        let first = pts.len();
        pts.extend(square(
            (2.0 * d, 0.0),
            0.02,
            std::f64::consts::FRAC_PI_4,
            0.0012,
        ));
        let parts = split_at_necks(&pts, 0.003, 0.006, 0.005);
        assert_eq!(parts.len(), 2);
        for p in &parts {
            // Cells at the neck hold points of both; they go to one side.
            let from_first = p.iter().filter(|&&i| (i as usize) < first).count();
            let purity = from_first.max(p.len() - from_first) as f64 / p.len() as f64;
            assert!(purity > 0.99, "parts are the two squares ({purity})");
        }
        // A 30 x 4 cm bar and a 16 cm disc-like square are one object each.
        let mut bar = Vec::new();
        for i in 0..250 {
            for j in 0..34 {
                bar.push(Point2::new(i as f64 * 0.0012, j as f64 * 0.0012));
            }
        }
        assert_eq!(split_at_necks(&bar, 0.003, 0.006, 0.005).len(), 1);
        let big = square((0.3, 0.1), 0.08, 0.3, 0.0012);
        assert_eq!(split_at_necks(&big, 0.003, 0.006, 0.005).len(), 1);
    }
}
