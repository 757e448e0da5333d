//! `orl calibrate hand-eye`: the depth-only hand-eye procedure. A sphere of known radius
//! stands on the table (a `[[targets]]` entry of the scenario gives its size and where it
//! roughly is); the arm takes the camera through stations around it, chosen for rotation
//! spread and reachability; at each, once the arm is at rest, frames come through
//! orl-camera (the stack's path, never the simulator's truth), perception's pipeline finds
//! the table and what stands on it, the sphere's centre is fitted in the camera frame, and
//! the hand's pose comes from the measured joints by forward kinematics.
//! `orl_calibration::solve_sphere` turns the stations into hand_T_camera with residuals.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use nalgebra::{Isometry3, Point3, Vector3};
use orl_calibration::{SphereOptions, SphereSample, SphereSeed, SphereSolution, solve_sphere};
use orl_motion::{CollisionOptions, CollisionWorld, RrtOptions};
use orl_perception::{DepthView, Perception, PerceptionConfig, SphereFitConfig, fit_sphere};
use orl_scenario::TargetShape;
use serde::Serialize;

use super::stack::Stack;
use super::viewpoint::{Reach, plan_tour, sphere_stations};
use super::{StackArgs, append_sim_args, camera_hand_eye, setup, toml_array};

#[derive(clap::Args, Debug)]
pub struct HandEyeArgs {
    /// Scenario of the cell with the sphere among its `[[targets]]` (e.g.
    /// scenarios/calibrate-hand-eye.toml).
    scenario: PathBuf,
    #[command(flatten)]
    stack: StackArgs,
    /// Where to write the hand-eye file (TOML: translation, quaternion_xyzw), as
    /// `orl-camera --hand-eye` reads it.
    #[arg(long)]
    out: PathBuf,
    /// The sphere target, by name (default: the scenario's only sphere).
    #[arg(long)]
    target: Option<String>,
    /// Stations to visit (6 to 40).
    #[arg(long, default_value_t = 12)]
    views: usize,
    /// Frames whose sphere centres are averaged at each station (1 to 10).
    #[arg(long, default_value_t = 3)]
    frames_per_view: usize,
    /// The mount to start from (a previous hand-eye file); default: the scenario's
    /// `camera.mount`.
    #[arg(long)]
    hand_eye: Option<PathBuf>,
    /// Simulation only: orl-sim mounts its camera off the scenario's mount by x,y,z,roll,
    /// pitch,yaw (m, rad; `orl-sim --camera-mount-offset`), a truth the stack is not told.
    #[arg(long, allow_hyphen_values = true)]
    sim_camera_mount_offset: Option<orl_sim_world::MountOffset>,
    /// Also write the whole report (stations, residuals, checks) as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
}

/// Settling time after the executive reports the arm at rest, before frames count.
const SETTLE: Duration = Duration::from_millis(150);
/// Half the window of heights the sphere's table may appear at, m.
const TABLE_WINDOW: f64 = 0.12;
/// Fewest stations whose sphere was found for a solve.
const MIN_STATIONS: usize = 6;

/// The stations' reports, the samples of those that found the sphere, how many stations
/// were planned, and those left out with the reason.
type Measured = (
    Vec<StationReport>,
    Vec<SphereSample>,
    usize,
    Vec<(String, String)>,
);

/// One station as measured.
#[derive(Debug, Clone, Serialize)]
struct StationReport {
    label: String,
    /// Sphere centre in the camera frame, m (mean over the frames), if found.
    centre_in_camera: Option<[f64; 3]>,
    /// Spread of the frames' centres about their mean, mm.
    frame_spread_mm: Option<f64>,
    /// Points of the sphere fit (first frame), its RMS (mm) and free radius (mm).
    inliers: Option<usize>,
    fit_rms_mm: Option<f64>,
    free_radius_mm: Option<f64>,
    /// Why the sphere was not found.
    missed: Option<String>,
    /// Distance of `H X c` from the solved sphere centre, mm.
    residual_mm: Option<f64>,
    /// Measured joints.
    q: [f64; 7],
}

#[derive(Debug, Clone, Serialize)]
struct Report {
    scenario: String,
    target: String,
    radius_m: f64,
    stations_planned: usize,
    stations_dropped: Vec<(String, String)>,
    stations: Vec<StationReport>,
    seed: &'static str,
    translation: [f64; 3],
    quaternion_xyzw: [f64; 4],
    sphere_in_base: [f64; 3],
    rms_mm: f64,
    max_mm: f64,
    /// The station (from 1, as printed) of the largest residual.
    max_station: usize,
    centre_spread_mm: f64,
    pairs_used: usize,
    axis_spread_deg: f64,
    largest_rotation_deg: f64,
    warnings: Vec<String>,
    /// How far the result is from the mount it started from.
    change_from_nominal_mm: f64,
    change_from_nominal_deg: f64,
    wall_s: f64,
}

pub fn run(args: &HandEyeArgs, stop: Arc<AtomicBool>) -> anyhow::Result<()> {
    let start = Instant::now();
    anyhow::ensure!(
        (MIN_STATIONS..=40).contains(&args.views),
        "--views {}: give {MIN_STATIONS} to 40 stations",
        args.views
    );
    anyhow::ensure!(
        (1..=10).contains(&args.frames_per_view),
        "--frames-per-view {}: give 1 to 10",
        args.frames_per_view
    );
    let mut setup = setup(&args.scenario, &args.stack)?;
    let scene = &setup.scene;
    let target = match &args.target {
        Some(name) => scene.target(name).with_context(|| {
            format!(
                "--target {name}: {} has no target of that name (targets: {})",
                args.scenario.display(),
                names(scene)
            )
        })?,
        None => match scene.targets.as_slice() {
            [one] => one,
            [] => bail!(
                "{}: no [[targets]] entry: put a sphere on the table, e.g. `[[targets]] name = \
                 \"sphere\", shape = {{ type = \"sphere\", radius = 0.05 }}, on = \"low_table\", \
                 xy = [0.6, 0.08]`",
                args.scenario.display()
            ),
            _ => bail!(
                "{}: several targets ({}): name one with --target",
                args.scenario.display(),
                names(scene)
            ),
        },
    };
    let TargetShape::Sphere { radius } = target.shape;
    let nominal = match &args.hand_eye {
        Some(path) => orl_capture::load_hand_eye(path)?,
        None => scene.camera.mount.isometry(),
    };
    // The frames' poses are taken back to the camera frame exactly, whatever mount orl-camera
    // used; its mount is what the calibration started from all the same.
    camera_hand_eye(&mut setup.graph, args.hand_eye.as_deref())?;
    if let Some(offset) = &args.sim_camera_mount_offset {
        let [x, y, z] = offset.translation;
        let [r, p, w] = offset.rpy;
        append_sim_args(
            &mut setup.graph,
            args.stack.backend,
            &[
                "--camera-mount-offset".into(),
                format!("{x},{y},{z},{r},{p},{w}"),
            ],
        )?;
    }
    let world = CollisionWorld::from_scene(
        scene,
        &setup.panda,
        &CollisionOptions {
            margin: 0.02,
            ..CollisionOptions::default()
        },
    )?;
    // The plane perception takes for the table must be the sphere's table: within a window
    // of its height wide enough for a mount that is a decimetre off (that much shifts the
    // table as the nominal mount sees it), and narrower than the gap to the floor or another
    // table.
    let support = scene
        .table(&target.support)
        .expect("a validated target stands on a table");
    let top = support.top_z() - scene.robot.base.translation.z;
    let mut perception = Perception::new(PerceptionConfig {
        table_height_range: Some([top - TABLE_WINDOW, top + TABLE_WINDOW]),
        ..PerceptionConfig::default()
    })?;
    let fit_config = SphereFitConfig::new(radius);
    let timeout = Duration::from_secs_f64(args.stack.timeout);

    let mut stack = Stack::start(
        &setup.graph,
        &setup.values,
        &setup.namespace,
        stop,
        Duration::from_secs(90),
    )?;
    let outcome = (|| -> anyhow::Result<Measured> {
        let q0 = stack.measured(0, Duration::from_secs(5))?.q;
        let reach = Reach::new(&setup.panda, &world, &nominal, q0);
        let stations = sphere_stations(&reach, &scene.camera, &target.centre, radius, args.views);
        tracing::info!(
            "{} stations around {} (radius {:.0} mm at {:.3?}) chosen for spread",
            stations.len(),
            target.name,
            radius * 1e3,
            target.centre.coords.as_slice()
        );
        let tour = plan_tour(&world, &q0, stations, &RrtOptions::default())?;
        for (label, why) in &tour.dropped {
            tracing::warn!("station {label}: no motion reaches it ({why}); left out");
        }
        anyhow::ensure!(
            tour.stations.len() >= MIN_STATIONS,
            "only {} reachable stations around {} (need {MIN_STATIONS}): move the sphere nearer \
             the middle of the arm's reach",
            tour.stations.len(),
            target.name
        );
        let planned = tour.stations.len();
        let mut reports = Vec::new();
        let mut samples = Vec::new();
        for (k, (station, path)) in tour.stations.iter().zip(&tour.paths).enumerate() {
            anyhow::ensure!(
                start.elapsed() < timeout,
                "timed out after {:.0} s",
                timeout.as_secs_f64()
            );
            let rest_ns = stack.move_along("calibration-view", path, Duration::from_secs(60))?;
            let settled = rest_ns + SETTLE.as_nanos() as u64;
            let frames =
                stack.frames_after(settled, args.frames_per_view, Duration::from_secs(5))?;
            let state = stack.measured(settled, Duration::from_secs(1))?;
            let base_t_hand = *setup.panda.link_poses(&state.q).hand();
            let mut centres = Vec::new();
            let mut first = None;
            let mut missed = None;
            for frame in &frames {
                match sphere_in_frame(&mut perception, frame, &fit_config) {
                    Ok((c, fit)) => {
                        centres.push(c);
                        first.get_or_insert(fit);
                    }
                    Err(e) => missed = Some(e.to_string()),
                }
            }
            let mut report = StationReport {
                label: station.label.clone(),
                centre_in_camera: None,
                frame_spread_mm: None,
                inliers: first.map(|f| f.inliers),
                fit_rms_mm: first.map(|f| f.rms * 1e3),
                free_radius_mm: first.map(|f| f.free_radius * 1e3),
                missed: None,
                residual_mm: None,
                q: state.q,
            };
            // A station counts only when every frame found the sphere: one that did not
            // saw something else too.
            if centres.len() == frames.len() {
                let mean =
                    centres.iter().map(|c| c.coords).sum::<Vector3<f64>>() / centres.len() as f64;
                let spread = centres
                    .iter()
                    .map(|c| (c.coords - mean).norm())
                    .fold(0.0, f64::max);
                report.centre_in_camera = Some(mean.into());
                report.frame_spread_mm = Some(spread * 1e3);
                samples.push(SphereSample {
                    base_t_hand,
                    centre_in_camera: Point3::from(mean),
                });
                tracing::info!(
                    "station {}/{planned} ({}): sphere at {:.4?} m in the camera ({} points, fit rms {:.2} mm)",
                    k + 1,
                    station.label,
                    mean.as_slice(),
                    first.map_or(0, |f| f.inliers),
                    first.map_or(0.0, |f| f.rms * 1e3)
                );
            } else {
                let why = missed.unwrap_or_default();
                tracing::warn!(
                    "station {}/{planned} ({}): sphere not found: {why}",
                    k + 1,
                    station.label
                );
                report.missed = Some(why);
            }
            reports.push(report);
        }
        stack.move_along("calibration-home", &tour.home, Duration::from_secs(60))?;
        Ok((reports, samples, planned, tour.dropped))
    })();
    stack.stop();
    let (mut reports, samples, planned, dropped) = outcome?;

    anyhow::ensure!(
        samples.len() >= MIN_STATIONS,
        "the sphere was found at {} of {} stations (need {MIN_STATIONS}); see the warnings above",
        samples.len(),
        reports.len()
    );
    let (solution, seed) = solve(&samples, &nominal)?;
    let mut used = solution.residuals.per_sample_mm.iter();
    for r in reports.iter_mut().filter(|r| r.centre_in_camera.is_some()) {
        r.residual_mm = used.next().copied();
    }
    let x = solution.hand_t_camera;
    write_hand_eye(&args.out, &x, &solution, &args.scenario)?;
    // Residuals count the stations that found the sphere; the report counts them all.
    let max_station = reports
        .iter()
        .enumerate()
        .filter(|(_, r)| r.centre_in_camera.is_some())
        .nth(solution.residuals.max_mm.1)
        .map_or(0, |(k, _)| k + 1);
    let q = x.rotation.quaternion();
    let report = Report {
        scenario: args.scenario.display().to_string(),
        target: target.name.clone(),
        radius_m: radius,
        stations_planned: planned,
        stations_dropped: dropped,
        stations: reports,
        seed,
        translation: x.translation.vector.into(),
        quaternion_xyzw: [q.i, q.j, q.k, q.w],
        sphere_in_base: solution.sphere_in_base.coords.into(),
        rms_mm: solution.residuals.rms_mm,
        max_mm: solution.residuals.max_mm.0,
        max_station,
        centre_spread_mm: solution.centre_spread_mm,
        pairs_used: solution.quality.pairs_used,
        axis_spread_deg: solution.quality.axis_spread_deg,
        largest_rotation_deg: solution.quality.largest_rotation_deg,
        warnings: solution
            .quality
            .warnings
            .iter()
            .map(ToString::to_string)
            .collect(),
        change_from_nominal_mm: (x.translation.vector - nominal.translation.vector).norm() * 1e3,
        change_from_nominal_deg: x.rotation.angle_to(&nominal.rotation).to_degrees(),
        wall_s: start.elapsed().as_secs_f64(),
    };
    print_report(&report, &args.out);
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("{}: cannot write the report", path.display()))?;
    }
    Ok(())
}

fn names(scene: &orl_scenario::SceneInstance) -> String {
    let names: Vec<&str> = scene.targets.iter().map(|t| t.name.as_str()).collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

/// The sphere's centre in the camera frame of one frame: perception's table plane and the
/// points above it, taken back to the camera frame by the pose the frame was stamped with
/// (whatever mount that used, the round trip is exact), then the sphere fit.
fn sphere_in_frame(
    perception: &mut Perception,
    frame: &orl_messages::DepthFrame,
    config: &SphereFitConfig,
) -> anyhow::Result<(Point3<f64>, orl_perception::SphereFit)> {
    let view = DepthView::from_frame(frame)?;
    perception.process(&view, view.capture_time_ns)?;
    let to_camera = view.camera_pose.inverse();
    let points: Vec<Point3<f64>> = perception
        .last_cloud()
        .points
        .iter()
        .map(|p| to_camera * p)
        .collect();
    let fit = fit_sphere(&points, config)?;
    Ok((fit.centre, fit))
}

/// Solves from the linear estimate and from the nominal mount; keeps the smaller RMS (both
/// converge on a good set; the linear one needs no nominal, the nominal one no 3-D spread).
fn solve(
    samples: &[SphereSample],
    nominal: &Isometry3<f64>,
) -> anyhow::Result<(SphereSolution, &'static str)> {
    let options = SphereOptions::default();
    let linear = solve_sphere(samples, SphereSeed::Linear, &options);
    let seeded = solve_sphere(samples, SphereSeed::Nominal(*nominal), &options);
    match (linear, seeded) {
        (Ok(a), Ok(b)) => Ok(if a.residuals.rms_mm <= b.residuals.rms_mm {
            (a, "linear")
        } else {
            (b, "nominal")
        }),
        (Ok(a), Err(e)) => {
            tracing::warn!("the solve from the nominal mount failed: {e}");
            Ok((a, "linear"))
        }
        (Err(e), Ok(b)) => {
            tracing::info!("the linear estimate failed ({e}); solved from the nominal mount");
            Ok((b, "nominal"))
        }
        (Err(_), Err(e)) => Err(e).context("the stations cannot determine the hand-eye transform"),
    }
}

/// Writes the file `orl_capture::load_hand_eye` reads, then reads it back with it.
fn write_hand_eye(
    path: &Path,
    x: &Isometry3<f64>,
    solution: &SphereSolution,
    scenario: &Path,
) -> anyhow::Result<()> {
    let q = x.rotation.quaternion();
    let text = format!(
        "# Optical frame of the D435 in the Franka Hand's frame (hand_T_camera), written by\n\
         # `orl calibrate hand-eye {}`: {} stations, residual rms {:.3} mm, max {:.3} mm.\n\
         translation = {}        # m\n\
         quaternion_xyzw = {}\n",
        scenario.display(),
        solution.residuals.per_sample_mm.len(),
        solution.residuals.rms_mm,
        solution.residuals.max_mm.0,
        toml_array(x.translation.vector.as_slice()),
        toml_array(&[q.i, q.j, q.k, q.w]),
    );
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    std::fs::write(path, &text)
        .with_context(|| format!("{}: cannot write the hand-eye file", path.display()))?;
    let back = orl_capture::load_hand_eye(path)?;
    anyhow::ensure!(
        (back.translation.vector - x.translation.vector).norm() < 1e-8
            && back.rotation.angle_to(&x.rotation) < 1e-8,
        "{}: the file does not read back as written",
        path.display()
    );
    Ok(())
}

fn print_report(r: &Report, out: &Path) {
    println!(
        "hand-eye calibration of {} from sphere `{}` (radius {:.1} mm): {} of {} stations \
         planned ({} left out unreachable)",
        r.scenario,
        r.target,
        r.radius_m * 1e3,
        r.stations.len(),
        r.stations_planned,
        r.stations_dropped.len()
    );
    println!("  #  residual   fit rms  free radius  frames spread  station");
    for (k, s) in r.stations.iter().enumerate() {
        match (&s.missed, s.residual_mm) {
            (None, Some(res)) => println!(
                "{:>3}  {:>6.3} mm  {:>5.2} mm  {:>8.2} mm  {:>10.3} mm  {}",
                k + 1,
                res,
                s.fit_rms_mm.unwrap_or(f64::NAN),
                s.free_radius_mm.unwrap_or(f64::NAN),
                s.frame_spread_mm.unwrap_or(f64::NAN),
                s.label
            ),
            (missed, _) => println!(
                "{:>3}  not used: {}  ({})",
                k + 1,
                missed.as_deref().unwrap_or("no sphere"),
                s.label
            ),
        }
    }
    println!(
        "checks: {} pairs used, rotation axis spread {:.1}°, largest rotation {:.1}°, sphere \
         centres spread {:.1} mm across their line in the camera",
        r.pairs_used, r.axis_spread_deg, r.largest_rotation_deg, r.centre_spread_mm
    );
    for w in &r.warnings {
        println!("warning: {w}");
    }
    println!(
        "residuals: rms {:.3} mm, max {:.3} mm (station {}); solved from the {} estimate",
        r.rms_mm, r.max_mm, r.max_station, r.seed
    );
    println!(
        "hand_T_camera: translation {:.5?} m, quaternion_xyzw {:.6?}; {:.2} mm and {:.3}° from \
         the mount it started from; sphere at {:.4?} m in the base",
        r.translation,
        r.quaternion_xyzw,
        r.change_from_nominal_mm,
        r.change_from_nominal_deg,
        r.sphere_in_base
    );
    println!("wrote {} in {:.1} s", out.display(), r.wall_s);
}
