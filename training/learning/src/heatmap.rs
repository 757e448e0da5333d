//! Θ's success probability over a table as a coloured grid, with its 0.5 boundary traced by
//! marching squares, the table's outline, the bar and the robot base (axes in metres).

use std::path::Path;

use orl_plot::plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use orl_plot::{FONT, font_available};

/// A scalar field sampled at cell centres of a regular grid over `[x0, x1] x [y0, y1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// x range of the grid's outer border, m.
    pub x: [f64; 2],
    /// y range of the grid's outer border, m.
    pub y: [f64; 2],
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// `values[iy * nx + ix]`: the field at the centre of cell (ix, iy).
    pub values: Vec<f64>,
}

impl Grid {
    /// The centre of cell (ix, iy).
    pub fn centre(&self, ix: usize, iy: usize) -> (f64, f64) {
        (
            self.x[0] + (ix as f64 + 0.5) * (self.x[1] - self.x[0]) / self.nx as f64,
            self.y[0] + (iy as f64 + 0.5) * (self.y[1] - self.y[0]) / self.ny as f64,
        )
    }

    /// Samples `f` (given all centres as rows of `[x, y]`, returning one value each).
    pub fn sample(
        x: [f64; 2],
        y: [f64; 2],
        nx: usize,
        ny: usize,
        f: impl FnOnce(&[[f64; 2]]) -> Result<Vec<f64>, TrainError>,
    ) -> Result<Self, TrainError> {
        if nx < 2 || ny < 2 {
            return Err(TrainError::config(
                "heatmap.cells",
                format!("{nx} x {ny}"),
                "needs at least 2 x 2 cells",
            ));
        }
        let mut grid = Self {
            x,
            y,
            nx,
            ny,
            values: Vec::new(),
        };
        let points: Vec<[f64; 2]> = (0..ny)
            .flat_map(|iy| (0..nx).map(move |ix| (ix, iy)))
            .map(|(ix, iy)| {
                let (cx, cy) = grid.centre(ix, iy);
                [cx, cy]
            })
            .collect();
        grid.values = f(&points)?;
        if grid.values.len() != nx * ny {
            return Err(TrainError::Data(format!(
                "heatmap: {} values for {} cells",
                grid.values.len(),
                nx * ny
            )));
        }
        Ok(grid)
    }

    fn at(&self, ix: usize, iy: usize) -> f64 {
        self.values[iy * self.nx + ix]
    }
}

/// Segments of the `level` contour of `grid` (marching squares over the cell centres, with
/// linear interpolation along the edges; saddles resolved by the mean of the four corners).
pub fn contour(grid: &Grid, level: f64) -> Vec<[(f64, f64); 2]> {
    let mut out = Vec::new();
    for iy in 0..grid.ny - 1 {
        for ix in 0..grid.nx - 1 {
            // Corners counter-clockwise from the lower left.
            let c = [(ix, iy), (ix + 1, iy), (ix + 1, iy + 1), (ix, iy + 1)];
            let v = c.map(|(i, j)| grid.at(i, j));
            let p = c.map(|(i, j)| grid.centre(i, j));
            let above = v.map(|x| x >= level);
            // The crossing on edge k (corner k to corner k + 1).
            let cross = |k: usize| {
                let (a, b) = (k, (k + 1) % 4);
                let t = if (v[b] - v[a]).abs() > 1e-300 {
                    ((level - v[a]) / (v[b] - v[a])).clamp(0.0, 1.0)
                } else {
                    0.5
                };
                (
                    p[a].0 + t * (p[b].0 - p[a].0),
                    p[a].1 + t * (p[b].1 - p[a].1),
                )
            };
            let edges: Vec<usize> = (0..4).filter(|&k| above[k] != above[(k + 1) % 4]).collect();
            match edges.len() {
                2 => out.push([cross(edges[0]), cross(edges[1])]),
                4 => {
                    // Saddle: corners 0 and 2 on one side, 1 and 3 on the other.
                    let centre_above = v.iter().sum::<f64>() / 4.0 >= level;
                    if centre_above == above[0] {
                        // 0's side connects through the centre: cut off corners 1 and 3.
                        out.push([cross(0), cross(1)]);
                        out.push([cross(2), cross(3)]);
                    } else {
                        out.push([cross(3), cross(0)]);
                        out.push([cross(1), cross(2)]);
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// A rectangle (possibly turned) drawn on the map: its centre, half extents and yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    /// Centre, m.
    pub centre: [f64; 2],
    /// Half extents, m.
    pub half_extents: [f64; 2],
    /// Yaw, rad.
    pub yaw: f64,
}

impl Footprint {
    fn corners(&self) -> Vec<(f64, f64)> {
        let (s, c) = self.yaw.sin_cos();
        let [hx, hy] = self.half_extents;
        [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy)]
            .iter()
            .map(|&(x, y)| {
                (
                    self.centre[0] + c * x - s * y,
                    self.centre[1] + s * x + c * y,
                )
            })
            .collect()
    }
}

/// What is drawn over the field besides it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapOverlay {
    /// Title above the map.
    pub title: String,
    /// Tables' tops.
    pub tables: Vec<Footprint>,
    /// Other rectangles (the bar).
    pub objects: Vec<Footprint>,
    /// The robot base's position.
    pub robot_base: Option<[f64; 2]>,
    /// Circles about the robot base (the goal ring), radii in m.
    pub rings: Vec<f64>,
    /// Where the classifier's data was drawn from (outside it the field is extrapolation),
    /// outlined in white with its label.
    pub data_region: Option<(Footprint, String)>,
}

/// Viridis at `t` in [0, 1] (piecewise linear between five of its stops).
pub fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let k = STOPS.iter().rposition(|s| s.0 <= t).unwrap_or(0).min(3);
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let u = (t - a.0) / (b.0 - a.0);
    let mix = |i: usize| (a.1[i] + u * (b.1[i] - a.1[i])).round() as u8;
    RGBColor(mix(0), mix(1), mix(2))
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Draws `grid` (values in [0, 1]) with its `level` contour and `overlay` over the plot
/// window `x` x `y` (m) to the PNG `out`.
pub fn plot_heatmap(
    grid: &Grid,
    level: f64,
    overlay: &MapOverlay,
    x: [f64; 2],
    y: [f64; 2],
    out: &Path,
) -> Result<(), TrainError> {
    // Equal scales on both axes: 600 px per metre of the wider side.
    let px_per_m = 900.0 / (x[1] - x[0]).max(y[1] - y[0]);
    let (plot_w, plot_h) = (
        ((x[1] - x[0]) * px_per_m) as u32,
        ((y[1] - y[0]) * px_per_m) as u32,
    );
    let text = font_available();
    let (left, bottom, top, bar_w) = if text {
        (70, 50, 40, 110)
    } else {
        (10, 10, 10, 40)
    };
    let size = (plot_w + left + bar_w + 20, plot_h + bottom + top);
    let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(out, e))?;
        let (map_area, bar_area) = root.split_horizontally(size.0 - bar_w);
        let mut builder = ChartBuilder::on(&map_area);
        builder.margin(10);
        if text {
            builder
                .caption(&overlay.title, (FONT, 20))
                .x_label_area_size(40)
                .y_label_area_size(55);
        }
        let mut chart = builder
            .build_cartesian_2d(x[0]..x[1], y[0]..y[1])
            .map_err(|e| plot_err(out, e))?;
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh();
        if text {
            mesh.x_desc("x (m)").y_desc("y (m)").label_style((FONT, 14));
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|e| plot_err(out, e))?;
        let (dx, dy) = (
            (grid.x[1] - grid.x[0]) / grid.nx as f64,
            (grid.y[1] - grid.y[0]) / grid.ny as f64,
        );
        chart
            .draw_series((0..grid.ny).flat_map(|iy| {
                (0..grid.nx).map(move |ix| {
                    let (cx, cy) = grid.centre(ix, iy);
                    Rectangle::new(
                        [
                            (cx - 0.5 * dx, cy - 0.5 * dy),
                            (cx + 0.5 * dx, cy + 0.5 * dy),
                        ],
                        viridis(grid.at(ix, iy)).filled(),
                    )
                })
            }))
            .map_err(|e| plot_err(out, e))?;
        for t in &overlay.tables {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    t.corners(),
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| plot_err(out, e))?;
        }
        for o in &overlay.objects {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    o.corners(),
                    RGBColor(200, 120, 40).mix(0.8).filled(),
                )))
                .map_err(|e| plot_err(out, e))?;
        }
        if let Some(b) = overlay.robot_base {
            for &r in &overlay.rings {
                let ring: Vec<(f64, f64)> = (0..=180)
                    .map(|k| {
                        let a = k as f64 * std::f64::consts::TAU / 180.0;
                        (b[0] + r * a.cos(), b[1] + r * a.sin())
                    })
                    .collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        ring,
                        RGBColor(120, 120, 120).stroke_width(1),
                    )))
                    .map_err(|e| plot_err(out, e))?;
            }
            chart
                .draw_series(std::iter::once(Circle::new((b[0], b[1]), 8, RED.filled())))
                .map_err(|e| plot_err(out, e))?;
            if text {
                chart
                    .draw_series(std::iter::once(Text::new(
                        "robot base",
                        (b[0] + 0.02, b[1] + 0.02),
                        (FONT, 14),
                    )))
                    .map_err(|e| plot_err(out, e))?;
            }
        }
        if let Some((region, label)) = &overlay.data_region {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    region.corners(),
                    WHITE.mix(0.9).stroke_width(1),
                )))
                .map_err(|e| plot_err(out, e))?;
            if text {
                let (x, y) = region.corners()[3];
                chart
                    .draw_series(std::iter::once(Text::new(
                        label.clone(),
                        (x + 0.01, y - 0.01),
                        (FONT, 13).into_font().color(&WHITE),
                    )))
                    .map_err(|e| plot_err(out, e))?;
            }
        }
        chart
            .draw_series(
                contour(grid, level)
                    .into_iter()
                    .map(|[a, b]| PathElement::new(vec![a, b], WHITE.stroke_width(3))),
            )
            .map_err(|e| plot_err(out, e))?;

        // The colour bar.
        let mut bar = ChartBuilder::on(&bar_area);
        bar.margin_top(top as i32)
            .margin_bottom(bottom as i32)
            .margin_right(10);
        if text {
            bar.y_label_area_size(50);
        }
        let mut bar = bar
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)
            .map_err(|e| plot_err(out, e))?;
        let mut mesh = bar.configure_mesh();
        mesh.disable_mesh().x_labels(0);
        if text {
            mesh.y_desc("success probability").label_style((FONT, 12));
        } else {
            mesh.y_labels(0);
        }
        mesh.draw().map_err(|e| plot_err(out, e))?;
        bar.draw_series((0..100).map(|k| {
            let (a, b) = (k as f64 / 100.0, (k + 1) as f64 / 100.0);
            Rectangle::new([(0.0, a), (1.0, b)], viridis(0.5 * (a + b)).filled())
        }))
        .map_err(|e| plot_err(out, e))?;
        bar.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, level), (1.0, level)],
            WHITE.stroke_width(3),
        )))
        .map_err(|e| plot_err(out, e))?;
        root.present().map_err(|e| plot_err(out, e))?;
    }
    orl_plot::save_png(out, size, &rgb).map_err(TrainError::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A radial field p = 1 - r / 0.5 around (0.5, 0): its 0.5 contour is the circle of
    /// radius 0.25, which every traced point must lie on (to the interpolation's accuracy).
    #[test]
    fn the_contour_of_a_radial_field_is_its_circle() {
        let grid = Grid::sample([0.0, 1.0], [-0.5, 0.5], 60, 60, |pts| {
            Ok(pts
                .iter()
                .map(|p| 1.0 - (p[0] - 0.5).hypot(p[1]) / 0.5)
                .collect())
        })
        .unwrap();
        let segments = contour(&grid, 0.5);
        assert!(segments.len() > 40, "{} segments", segments.len());
        for s in &segments {
            for &(x, y) in s {
                let r = (x - 0.5).hypot(y);
                assert!((r - 0.25).abs() < 2e-3, "point ({x}, {y}) at r = {r}");
            }
        }
        // The segments close into a loop: every end point is shared by two segments.
        let key = |p: (f64, f64)| ((p.0 * 1e9).round() as i64, (p.1 * 1e9).round() as i64);
        let mut count = std::collections::HashMap::new();
        for s in &segments {
            for &p in s {
                *count.entry(key(p)).or_insert(0) += 1;
            }
        }
        assert!(count.values().all(|&c| c == 2), "open contour");
        // A field entirely above the level has no contour.
        let flat = Grid::sample([0.0, 1.0], [0.0, 1.0], 5, 5, |p| Ok(vec![0.9; p.len()])).unwrap();
        assert!(contour(&flat, 0.5).is_empty());
    }

    #[test]
    fn a_heatmap_png_is_written() {
        let grid = Grid::sample([0.25, 1.25], [-0.25, 0.25], 40, 20, |pts| {
            Ok(pts.iter().map(|p| 1.0 - (p[0] - 0.25)).collect())
        })
        .unwrap();
        let out = std::env::temp_dir().join(format!("orl-heatmap-{}.png", std::process::id()));
        let overlay = MapOverlay {
            title: "test".into(),
            tables: vec![Footprint {
                centre: [0.75, 0.0],
                half_extents: [0.5, 0.25],
                yaw: 0.0,
            }],
            objects: vec![Footprint {
                centre: [0.45, 0.0],
                half_extents: [0.15, 0.02],
                yaw: 0.0,
            }],
            robot_base: Some([0.0, 0.0]),
            data_region: Some((
                Footprint {
                    centre: [0.9, 0.0],
                    half_extents: [0.2, 0.2],
                    yaw: 0.0,
                },
                "data".into(),
            )),
            rings: vec![0.35, 0.6],
        };
        plot_heatmap(&grid, 0.5, &overlay, [-0.1, 1.3], [-0.45, 0.45], &out).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        std::fs::remove_file(&out).unwrap();
    }
}
