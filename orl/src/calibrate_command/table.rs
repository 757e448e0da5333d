//! `orl calibrate table`: the tops and edges of the scenario's tables measured from views
//! along each side that the arm reaches, written as a scenario overlay (orl_scenario's
//! `Overlay`) that `orl-planner --overlay`, `orl-perception --overlay` and `orl run
//! --overlay` lay over the scenario.
//!
//! Each view goes through perception's own pipeline (RANSAC plane, outline, straight edges
//! re-measured in the image): the table's plane and the edges that lie along one of its
//! sides. Over all views the top is the inlier-weighted mean height of the planes at the
//! table's centre; each side seen becomes one line fitted through its edges' points; the yaw
//! is their support-weighted mean direction; the centre and size follow from the sides seen
//! (both sides of an axis: their midpoint and distance; one: that side and the file's size;
//! none: the file's centre along that axis).

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::Context;
use nalgebra::{Isometry3, Matrix2, Point2, Point3, Vector2, Vector3};
use orl_motion::{CollisionOptions, CollisionWorld, RrtOptions};
use orl_perception::{DepthView, Perception, PerceptionConfig};
use orl_scenario::{MeasuredEdge, MeasuredTable, OverlayFile, Scenario, Table, TableOverlay};

use super::stack::Stack;
use super::viewpoint::{Reach, Station, look_at, plan_tour, spread_choice};
use super::{StackArgs, camera_hand_eye, setup};

#[derive(clap::Args, Debug)]
pub struct TableArgs {
    /// Scenario of the cell (its tables as designed: where to look, and the sizes of sides
    /// not seen).
    scenario: PathBuf,
    #[command(flatten)]
    stack: StackArgs,
    /// Where to write the scenario overlay (TOML).
    #[arg(long)]
    out: PathBuf,
    /// Tables to calibrate, by name (repeat; default: every table of the scenario).
    #[arg(long = "table")]
    tables: Vec<String>,
    /// Views along each side of a table, at most.
    #[arg(long, default_value_t = 2)]
    views_per_side: usize,
    /// Frames processed at each view (1 to 5).
    #[arg(long, default_value_t = 2)]
    frames_per_view: usize,
    /// The camera's hand-eye file (`orl calibrate hand-eye --out`); default: the scenario's
    /// `camera.mount`.
    #[arg(long)]
    hand_eye: Option<PathBuf>,
}

/// Heights of the camera above the top it looks at, tried in turn, m: from the first the
/// D435 sees 0.8 x 0.5 m of it; the lower ones reach a high table's far sides.
const VIEW_HEIGHTS: [f64; 3] = [0.45, 0.36, 0.28];
/// How far inside a side the line of sight meets the top, m: the edge in view, the table
/// filling the middle of it (perception takes the plane with most support there).
const VIEW_INSET: f64 = 0.12;
/// An edge belongs to a side when it runs within this of the side's direction, rad ...
const SIDE_ANGLE: f64 = 0.2;
/// ... and its middle lies within this of the side's line as designed, m.
const SIDE_DISTANCE: f64 = 0.08;
/// A plane is this table's when its height at the view's aim is within this of the top, m.
const TOP_WINDOW: f64 = 0.06;
const SETTLE: Duration = Duration::from_millis(150);

/// The four sides of a table's box: name, outward normal and direction (table frame, xy).
const SIDES: [(&str, [f64; 2], [f64; 2]); 4] = [
    ("+x", [1.0, 0.0], [0.0, 1.0]),
    ("-x", [-1.0, 0.0], [0.0, 1.0]),
    ("+y", [0.0, 1.0], [1.0, 0.0]),
    ("-y", [0.0, -1.0], [1.0, 0.0]),
];

struct View {
    table: String,
    side: &'static str,
    aim: Point3<f64>,
}

/// What the views saw of one table.
#[derive(Default)]
struct Seen {
    /// (height of the plane at the table's centre, normal, inliers, rms) per frame.
    planes: Vec<PlaneSeen>,
    /// Points along each side's edges (world xy), with the edges' support.
    sides: [Vec<(Point2<f64>, f64)>; 4],
    support: [usize; 4],
    frames: usize,
}

pub fn run(args: &TableArgs, stop: Arc<AtomicBool>) -> anyhow::Result<()> {
    let start = Instant::now();
    anyhow::ensure!(
        (1..=5).contains(&args.views_per_side),
        "--views-per-side {}: give 1 to 5",
        args.views_per_side
    );
    anyhow::ensure!(
        (1..=5).contains(&args.frames_per_view),
        "--frames-per-view {}: give 1 to 5",
        args.frames_per_view
    );
    let mut setup = setup(&args.scenario, &args.stack)?;
    camera_hand_eye(&mut setup.graph, args.hand_eye.as_deref())?;
    let scene = &setup.scene;
    let tables: Vec<&Table> = if args.tables.is_empty() {
        scene.tables.iter().collect()
    } else {
        args.tables
            .iter()
            .map(|name| {
                scene.table(name).with_context(|| {
                    let known: Vec<&str> = scene.tables.iter().map(|t| t.name.as_str()).collect();
                    format!(
                        "--table {name}: no such table in {} (tables: {})",
                        args.scenario.display(),
                        known.join(", ")
                    )
                })
            })
            .collect::<anyhow::Result<_>>()?
    };
    let mount = match &args.hand_eye {
        Some(path) => orl_capture::load_hand_eye(path)?,
        None => scene.camera.mount.isometry(),
    };
    let world = CollisionWorld::from_scene(
        scene,
        &setup.panda,
        &CollisionOptions {
            margin: 0.02,
            ..CollisionOptions::default()
        },
    )?;
    let base = scene.robot.base;
    let mut perceptions: Vec<(String, Perception)> = tables
        .iter()
        .map(|t| {
            let top = t.top_z() - base.translation.z;
            let config = PerceptionConfig {
                table_height_range: Some([top - TOP_WINDOW, top + TOP_WINDOW]),
                ..PerceptionConfig::default()
            };
            Ok((t.name.clone(), Perception::new(config)?))
        })
        .collect::<anyhow::Result<_>>()?;

    let mut stack = Stack::start(
        &setup.graph,
        &setup.values,
        &setup.namespace,
        stop,
        Duration::from_secs(90),
    )?;
    let timeout = Duration::from_secs_f64(args.stack.timeout);
    let outcome = (|| -> anyhow::Result<Vec<(String, Seen, Vec<String>)>> {
        let q0 = stack.measured(0, Duration::from_secs(5))?.q;
        let reach = Reach::new(&setup.panda, &world, &mount, q0);
        let mut stations = Vec::new();
        let mut views = Vec::new();
        let mut unseen: Vec<(String, Vec<String>)> = Vec::new();
        for t in &tables {
            let mut missing = Vec::new();
            for (side, normal, along) in SIDES {
                let chosen = side_stations(&reach, t, normal, along, args.views_per_side);
                if chosen.is_empty() {
                    missing.push(side.to_owned());
                }
                for (station, aim) in chosen {
                    views.push(View {
                        table: t.name.clone(),
                        side,
                        aim,
                    });
                    stations.push(station);
                }
            }
            unseen.push((t.name.clone(), missing));
        }
        // The views keep their order in the tour through labels.
        for (s, v) in stations.iter_mut().zip(&views) {
            s.label = format!(
                "{} {} aim {:.2?}",
                v.table,
                v.side,
                v.aim.coords.xy().as_slice()
            );
        }
        let labels: Vec<String> = stations.iter().map(|s| s.label.clone()).collect();
        let tour = plan_tour(&world, &q0, stations, &RrtOptions::default())?;
        for (label, why) in &tour.dropped {
            tracing::warn!("view {label}: no motion reaches it ({why}); left out");
        }
        anyhow::ensure!(
            !tour.stations.is_empty(),
            "no view of any table is reachable"
        );
        let mut seen: Vec<Seen> = tables.iter().map(|_| Seen::default()).collect();
        for (k, (station, path)) in tour.stations.iter().zip(&tour.paths).enumerate() {
            anyhow::ensure!(
                start.elapsed() < timeout,
                "timed out after {:.0} s",
                timeout.as_secs_f64()
            );
            let view = &views[labels
                .iter()
                .position(|l| *l == station.label)
                .expect("own label")];
            let t = tables
                .iter()
                .position(|t| t.name == view.table)
                .expect("own table");
            let rest_ns = stack.move_along("calibration-view", path, Duration::from_secs(60))?;
            let settled = rest_ns + SETTLE.as_nanos() as u64;
            let frames =
                stack.frames_after(settled, args.frames_per_view, Duration::from_secs(5))?;
            let perception = &mut perceptions[t].1;
            for frame in &frames {
                let found = measure(perception, frame, &base, tables[t], &view.aim);
                match found {
                    Ok((plane, edges)) => {
                        seen[t].planes.push(plane);
                        seen[t].frames += 1;
                        for (side, points, support) in edges {
                            seen[t].sides[side]
                                .extend(points.into_iter().map(|p| (p, support as f64)));
                            seen[t].support[side] += support;
                        }
                    }
                    Err(e) => tracing::warn!("view {} ({}): {e}", k + 1, station.label),
                }
            }
            tracing::info!(
                "view {}/{} ({}): {} plane(s) of {} so far, edge support per side {:?}",
                k + 1,
                tour.stations.len(),
                station.label,
                seen[t].planes.len(),
                view.table,
                seen[t].support
            );
        }
        stack.move_along("calibration-home", &tour.home, Duration::from_secs(60))?;
        Ok(tables
            .iter()
            .zip(seen)
            .zip(unseen)
            .map(|((t, s), (_, missing))| (t.name.clone(), s, missing))
            .collect())
    })();
    stack.stop();
    let measured = outcome?;

    let mut overlay = OverlayFile {
        scenario: Some(scene.scenario.clone()),
        tables: Vec::new(),
    };
    let mut not_measured = Vec::new();
    for ((name, seen, unreachable), table) in measured.iter().zip(&tables) {
        if seen.planes.is_empty() {
            let why = format!(
                "table {name}: not measured: no view found its top (a plane within {:.0} mm of \
                 {:.3} m){}",
                TOP_WINDOW * 1e3,
                table.top_z(),
                if unreachable.len() == SIDES.len() {
                    ", no side has a reachable view"
                } else {
                    ""
                }
            );
            // A table asked for by name must be measured; of every table, those the arm
            // cannot see are left to the file, and said so.
            anyhow::ensure!(args.tables.is_empty(), "{why}");
            println!("{why}; left out of the overlay (the file's values stand)");
            not_measured.push(name.clone());
            continue;
        }
        let entry = fuse(table, seen);
        print_table(table, &entry, unreachable);
        overlay.tables.push(entry);
    }
    anyhow::ensure!(
        !overlay.tables.is_empty(),
        "no table of {} was measured ({})",
        args.scenario.display(),
        not_measured.join(", ")
    );
    let text = format!(
        "# Scenario overlay written by `orl calibrate table {}` ({} backend): the tables as\n\
         # measured. Give it to orl run, orl-planner and orl-perception with --overlay.\n{}",
        args.scenario.display(),
        args.stack.backend.name(),
        toml::to_string(&overlay).context("writing the overlay")?
    );
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    std::fs::write(&args.out, text)
        .with_context(|| format!("{}: cannot write the overlay", args.out.display()))?;
    // What was written is what the loader takes.
    Scenario::load_with_overlay(&args.scenario, Some(&args.out))?;
    println!(
        "wrote {} in {:.1} s",
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The camera at `eye` looking at `aim` with the edge (direction `along`, table frame) as
/// near the image's long axis as the arm reaches, if it reaches any roll.
fn edge_view(
    reach: &Reach,
    table: &Table,
    along: &Vector2<f64>,
    eye: &Point3<f64>,
    aim: &Point3<f64>,
) -> Option<Station> {
    let edge_dir = table.pose.rotation * Vector3::new(along.x, along.y, 0.0);
    let mut rolls: Vec<(f64, f64)> = [0.0, FRAC_PI_2, PI, -FRAC_PI_2]
        .iter()
        .map(|&roll| {
            let c = look_at(eye, aim, roll);
            (roll, (c.rotation * Vector3::x()).dot(&edge_dir).abs())
        })
        .collect();
    rolls.sort_by(|x, y| y.1.total_cmp(&x.1));
    rolls.into_iter().find_map(|(roll, _)| {
        let camera = look_at(eye, aim, roll);
        reach.configuration(&camera).map(|q| Station {
            q,
            camera,
            label: String::new(),
            predicted: Vector3::zeros(),
        })
    })
}

/// Up to `count` reachable views of one side, spread along it, each with its aim.
fn side_stations(
    reach: &Reach,
    table: &Table,
    normal: [f64; 2],
    along: [f64; 2],
    count: usize,
) -> Vec<(Station, Point3<f64>)> {
    let h = table.half_extents;
    let (n, a) = (Vector2::from(normal), Vector2::from(along));
    let reach_out = h.x * n.x.abs() + h.y * n.y.abs();
    let half_length = h.x * a.x.abs() + h.y * a.y.abs();
    let mut candidates = Vec::new();
    let steps = 9;
    for i in 0..steps {
        let u = (half_length - 0.15).max(0.0) * (2.0 * i as f64 / (steps - 1) as f64 - 1.0);
        let local = n * (reach_out - VIEW_INSET) + a * u;
        let aim = table.pose * Point3::new(local.x, local.y, h.z);
        // Straight down, else leaning back from the side (the edge nearer the image's middle),
        // each from the highest viewpoint the arm reaches.
        for tilt in [0.0f64, 0.3] {
            let outward = table.pose.rotation * Vector3::new(n.x, n.y, 0.0);
            if let Some(station) = VIEW_HEIGHTS.iter().find_map(|&height| {
                let eye = aim + (Vector3::z() * tilt.cos() - outward * tilt.sin()) * height;
                edge_view(reach, table, &a, &eye, &aim)
            }) {
                candidates.push((station, aim));
            }
        }
    }
    // Spread along the side: the aims far apart.
    let aims: Vec<Point3<f64>> = candidates.iter().map(|(_, a)| *a).collect();
    let stations: Vec<Station> = candidates
        .iter()
        .enumerate()
        .map(|(i, (s, _))| Station {
            predicted: aims[i].coords,
            ..s.clone()
        })
        .collect();
    spread_choice(stations, count, |x, y| (x.predicted - y.predicted).norm())
        .into_iter()
        .map(|s| {
            let aim = Point3::from(s.predicted);
            (s, aim)
        })
        .collect()
}

type EdgePoints = (usize, Vec<Point2<f64>>, usize);
/// A frame's plane: its height at the table's centre, its normal, inliers and RMS.
type PlaneSeen = (f64, Vector3<f64>, usize, f64);
/// A side's line: a point on it, its direction and the RMS of its points about it.
type SideLine = (Point2<f64>, Vector2<f64>, f64);

/// One frame's plane (height at the table's centre, normal, inliers, rms) and its edges that
/// lie along a side of `table` (side index, points every 5 mm along it in world xy, support).
fn measure(
    perception: &mut Perception,
    frame: &orl_messages::DepthFrame,
    base: &Isometry3<f64>,
    table: &Table,
    aim: &Point3<f64>,
) -> anyhow::Result<(PlaneSeen, Vec<EdgePoints>)> {
    let view = DepthView::from_frame(frame)?;
    let estimate = perception.process(&view, view.capture_time_ns)?;
    let normal = base.rotation * estimate.plane.normal;
    let offset = estimate.plane.offset + normal.dot(&base.translation.vector);
    let height_at = |x: f64, y: f64| (offset - normal.x * x - normal.y * y) / normal.z;
    let at_aim = height_at(aim.x, aim.y);
    anyhow::ensure!(
        (at_aim - table.top_z()).abs() < TOP_WINDOW,
        "the plane seen is {:.3} m high at the aim, not {}'s top ({:.3} m)",
        at_aim,
        table.name,
        table.top_z()
    );
    let c = table.pose.translation.vector;
    let plane = (
        height_at(c.x, c.y),
        normal,
        estimate.plane.inliers,
        estimate.plane.rms,
    );
    let yaw = table.pose.rotation.euler_angles().2;
    let mut edges = Vec::new();
    for e in &estimate.edges {
        let (s, t) = (base * e.start, base * e.end);
        let d = (t - s).xy();
        if d.norm() < 1e-6 {
            continue;
        }
        let middle = Point2::from((s.coords.xy() + t.coords.xy()) / 2.0);
        for (k, (_, normal, along)) in SIDES.iter().enumerate() {
            let rot = nalgebra::Rotation2::new(yaw);
            let (n, a) = (rot * Vector2::from(*normal), rot * Vector2::from(*along));
            let angle = (d.normalize().dot(&a)).abs().min(1.0).acos();
            let out =
                table.half_extents.x * normal[0].abs() + table.half_extents.y * normal[1].abs();
            let side_point = c.xy() + n * out;
            let off = (middle.coords - side_point).dot(&n).abs();
            if angle < SIDE_ANGLE && off < SIDE_DISTANCE {
                let steps = (d.norm() / 0.005).ceil().max(1.0) as usize;
                let points = (0..=steps)
                    .map(|i| Point2::from(s.coords.xy() + d * (i as f64 / steps as f64)))
                    .collect();
                edges.push((k, points, e.support));
                break;
            }
        }
    }
    Ok((plane, edges))
}

/// A weighted total-least-squares line: a point on it and its unit direction, and the RMS
/// distance of the points to it.
fn fit_line(points: &[(Point2<f64>, f64)]) -> SideLine {
    let w: f64 = points.iter().map(|(_, w)| w).sum();
    let mean = points
        .iter()
        .map(|(p, w)| p.coords * *w)
        .sum::<Vector2<f64>>()
        / w;
    let cov = points
        .iter()
        .map(|(p, w)| (p.coords - mean) * (p.coords - mean).transpose() * *w)
        .sum::<Matrix2<f64>>()
        / w;
    let eigen = cov.symmetric_eigen();
    let i = if eigen.eigenvalues[0] > eigen.eigenvalues[1] {
        0
    } else {
        1
    };
    let dir = eigen.eigenvectors.column(i).into_owned().normalize();
    let rms = eigen.eigenvalues[1 - i].max(0.0).sqrt();
    (Point2::from(mean), dir, rms)
}

/// The overlay entry of one table from what its views saw.
fn fuse(table: &Table, seen: &Seen) -> TableOverlay {
    let weight: f64 = seen.planes.iter().map(|p| p.2 as f64).sum();
    let top_z = seen.planes.iter().map(|p| p.0 * p.2 as f64).sum::<f64>() / weight;
    let normal = seen
        .planes
        .iter()
        .map(|p| p.1 * p.2 as f64)
        .sum::<Vector3<f64>>()
        .normalize();
    let plane_rms = (seen
        .planes
        .iter()
        .map(|p| p.3 * p.3 * p.2 as f64)
        .sum::<f64>()
        / weight)
        .sqrt();
    let nominal_yaw = table.pose.rotation.euler_angles().2;
    // Each side seen: its line, and the yaw it says (x sides run along the table's y).
    let mut lines: [Option<SideLine>; 4] = [None; 4];
    let (mut yaw_sum, mut yaw_weight) = (0.0, 0.0);
    for (k, points) in seen.sides.iter().enumerate() {
        if points.len() < 10 {
            continue;
        }
        let line = fit_line(points);
        let mut angle = line.1.y.atan2(line.1.x) - if k < 2 { FRAC_PI_2 } else { 0.0 };
        // A line's direction is known up to a half turn.
        while angle - nominal_yaw > FRAC_PI_2 {
            angle -= PI;
        }
        while angle - nominal_yaw < -FRAC_PI_2 {
            angle += PI;
        }
        let w = seen.support[k] as f64;
        yaw_sum += angle * w;
        yaw_weight += w;
        lines[k] = Some(line);
    }
    let yaw = if yaw_weight > 0.0 {
        yaw_sum / yaw_weight
    } else {
        nominal_yaw
    };
    let rot = nalgebra::Rotation2::new(yaw);
    let (ex, ey) = (rot * Vector2::x(), rot * Vector2::y());
    let nominal_centre = table.pose.translation.vector.xy();
    let h = table.half_extents;
    // Along one axis: from its two sides, or one and the file's half size, or the file.
    let along = |axis: &Vector2<f64>, plus: usize, minus: usize, half: f64| -> (f64, f64) {
        let at = |k: usize| lines[k].map(|(p, _, _)| p.coords.dot(axis));
        match (at(plus), at(minus)) {
            (Some(a), Some(b)) => (0.5 * (a + b), a - b),
            (Some(a), None) => (a - half, 2.0 * half),
            (None, Some(b)) => (b + half, 2.0 * half),
            (None, None) => (nominal_centre.dot(axis), 2.0 * half),
        }
    };
    let (cx, sx) = along(&ex, 0, 1, h.x);
    let (cy, sy) = along(&ey, 2, 3, h.y);
    let centre_xy = ex * cx + ey * cy;
    let bottom = table.pose.translation.z - h.z;
    let edges = lines
        .iter()
        .enumerate()
        .filter_map(|(k, line)| {
            let (p, d, _) = (*line)?;
            // The seen extent of the side along its line.
            let ts: Vec<f64> = seen.sides[k].iter().map(|(q, _)| (q - p).dot(&d)).collect();
            let (lo, hi) = ts
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
                    (a.min(t), b.max(t))
                });
            let z = |q: Point2<f64>| {
                top_z
                    - (normal.x * (q.x - nominal_centre.x) + normal.y * (q.y - nominal_centre.y))
                        / normal.z
            };
            let (s, e) = (p + d * lo, p + d * hi);
            Some(MeasuredEdge {
                side: SIDES[k].0.to_owned(),
                start: [s.x, s.y, z(s)],
                end: [e.x, e.y, z(e)],
                support: seen.support[k],
            })
        })
        .collect();
    TableOverlay {
        name: table.name.clone(),
        center: Some([centre_xy.x, centre_xy.y, 0.5 * (top_z + bottom)]),
        size: Some([sx, sy, top_z - bottom]),
        yaw: Some(yaw),
        measured: Some(MeasuredTable {
            top_z,
            normal: normal.into(),
            plane_rms_mm: plane_rms * 1e3,
            views: seen.frames,
            edges,
        }),
    }
}

fn print_table(table: &Table, t: &TableOverlay, unreachable: &[String]) {
    let Some(m) = &t.measured else { return };
    let [cx, cy, _] = t.center.unwrap_or_default();
    let c = table.pose.translation.vector;
    println!(
        "table {}: top at {:.4} m ({:+.1} mm from the file), normal tilted {:.2}° from vertical, \
         plane rms {:.2} mm over {} frame(s); yaw {:.3}° ({:+.3}°); centre ({:.4}, {:.4}) m \
         ({:+.1}, {:+.1} mm)",
        t.name,
        m.top_z,
        (m.top_z - table.top_z()) * 1e3,
        Vector3::from(m.normal).angle(&Vector3::z()).to_degrees(),
        m.plane_rms_mm,
        m.views,
        t.yaw.unwrap_or_default().to_degrees(),
        (t.yaw.unwrap_or_default() - table.pose.rotation.euler_angles().2).to_degrees(),
        cx,
        cy,
        (cx - c.x) * 1e3,
        (cy - c.y) * 1e3
    );
    for e in &m.edges {
        println!(
            "  side {}: {:.3?} to {:.3?} ({} outline cells)",
            e.side, e.start, e.end, e.support
        );
    }
    let seen: Vec<&str> = m.edges.iter().map(|e| e.side.as_str()).collect();
    let not_seen: Vec<&str> = orl_scenario::SIDES
        .iter()
        .copied()
        .filter(|s| !seen.contains(s))
        .collect();
    if !not_seen.is_empty() {
        println!(
            "  sides not measured (the file's size kept there): {} (no reachable view: {})",
            not_seen.join(", "),
            if unreachable.is_empty() {
                "none".to_owned()
            } else {
                unreachable.join(", ")
            }
        );
    }
}
