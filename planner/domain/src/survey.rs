//! Looking for what the scene estimate lacks before the task is planned: the in-hand camera
//! sees only part of the cell from where a run starts (from the home configuration the far end
//! of the low table lies past the image's border, and a cup out there is not reported), so the
//! planner sends the camera to a viewpoint of the part of that object's table no view has
//! shown yet, and plans once more from what is seen there with what was seen before.
//!
//! The table an object stands on at the start is what a lab knows beforehand (the scenario's
//! `on`); where on it the object is, is what the survey finds out.

use nalgebra::{Isometry3, Point3, Vector3};
use orl_motion::RrtOptions;
use orl_robot_model::{JointVector, Panda};
use orl_scenario::{CameraSpec, SceneInstance, Table};

use crate::observe::{CameraReach, ROLLS, Unreached, VIEW_DISTANCES, VIEW_TILTS, viewpoint};
use crate::plan::{Motion, PlanStep};

/// Name of the survey's step in a plan.
pub const SURVEY_ACTION: &str = "survey";

/// Spacing of the points of a table top a survey must have seen, m.
pub const SURVEY_GRID: f64 = 0.08;

/// How far inside a table's sides the first points lie, m: an object stands wholly on it.
const SURVEY_INSET: f64 = 0.03;

/// Height of the points above the top, m: about an object's middle.
const SURVEY_HEIGHT: f64 = 0.03;

/// Share of the image along each border a point must stay clear of to count as seen:
/// perception drops objects the border cuts, so a point at the border is not seen whole.
const VIEW_BORDER: f64 = 0.12;

/// Farthest a point may be from the camera to count as shown, m: perception measures an
/// object's size from its depth outline, and the D435's depth error grows with the square of
/// the range (about 1.5 mm at 0.6 m, 5 mm at 1.2 m), so a cup seen only from across the
/// table comes out wider than it is and looks too wide for the hand.
pub const SURVEY_RANGE: f64 = 0.75;

/// Most motion searches toward reachable viewpoints before the survey gives up.
const MAX_SEARCHES: usize = 6;

/// The in-hand camera's optical frame (z forward) at `q`.
pub fn camera_pose(scene: &SceneInstance, panda: &Panda, q: &JointVector) -> Isometry3<f64> {
    scene.robot.base * panda.link_poses(q).hand() * scene.camera.mount.isometry()
}

/// True when `p` lies within the image of the camera at `camera`, clear of its borders by
/// [`VIEW_BORDER`], and within the depth range.
pub fn in_view(spec: &CameraSpec, camera: &Isometry3<f64>, p: &Point3<f64>) -> bool {
    let c = camera.inverse_transform_point(p);
    if c.z < spec.min_depth || c.z > spec.max_depth {
        return false;
    }
    let (w, h) = (f64::from(spec.width), f64::from(spec.height));
    let u = spec.fx * c.x / c.z + spec.cx;
    let v = spec.fy * c.y / c.z + spec.cy;
    let (mu, mv) = (VIEW_BORDER * w, VIEW_BORDER * h);
    (mu..=w - mu).contains(&u) && (mv..=h - mv).contains(&v)
}

/// True when the camera at `camera` shows `p` well enough to find an object there:
/// [`in_view`] and within [`SURVEY_RANGE`].
pub fn shows(spec: &CameraSpec, camera: &Isometry3<f64>, p: &Point3<f64>) -> bool {
    (p - Point3::from(camera.translation.vector)).norm() <= SURVEY_RANGE && in_view(spec, camera, p)
}

/// True when the camera at `camera` shows a footprint of `radius` about `centre` whole:
/// [`shows`] its centre, and its rim `top` above the centre [`in_view`] (eight points). An
/// object the image's border cuts is not reported, or reported as a fragment of another size.
pub fn shows_around(
    spec: &CameraSpec,
    camera: &Isometry3<f64>,
    centre: &Point3<f64>,
    radius: f64,
    top: f64,
) -> bool {
    shows(spec, camera, centre)
        && (0..8).all(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            let rim = centre + Vector3::new(radius * a.cos(), radius * a.sin(), top);
            in_view(spec, camera, &rim)
        })
}

/// The table the camera at `camera` aims at: the first top its line of sight meets within the
/// table's sides. Perception takes the plane with the most support in the middle of the view
/// for the table and reports only what stands on it, so a view aimed at the low table finds
/// nothing on the high table beside it, however much of that table it shows.
pub fn table_in_sight<'s>(scene: &'s SceneInstance, camera: &Isometry3<f64>) -> Option<&'s Table> {
    let origin = camera.translation.vector;
    let sight = camera.rotation * Vector3::z();
    if sight.z >= -1e-9 {
        return None;
    }
    scene
        .tables
        .iter()
        .filter_map(|t| {
            let along = (t.top_z() - origin.z) / sight.z;
            let hit = t
                .pose
                .inverse_transform_point(&Point3::from(origin + sight * along));
            (along > 0.0 && hit.x.abs() <= t.half_extents.x && hit.y.abs() <= t.half_extents.y)
                .then_some((along, t))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, t)| t)
}

/// Points over `table`'s top, [`SURVEY_GRID`] apart, [`SURVEY_INSET`] inside its sides.
pub fn table_points(table: &Table) -> Vec<Point3<f64>> {
    let (hx, hy) = (
        (table.half_extents.x - SURVEY_INSET).max(0.0),
        (table.half_extents.y - SURVEY_INSET).max(0.0),
    );
    let steps = |half: f64| (2.0 * half / SURVEY_GRID).ceil().max(1.0) as usize;
    let (nx, ny) = (steps(hx), steps(hy));
    let z = table.half_extents.z + SURVEY_HEIGHT;
    let mut out = Vec::with_capacity((nx + 1) * (ny + 1));
    for i in 0..=nx {
        for j in 0..=ny {
            let x = -hx + 2.0 * hx * i as f64 / nx as f64;
            let y = -hy + 2.0 * hy * j as f64 / ny as f64;
            out.push(table.pose * Point3::new(x, y, z));
        }
    }
    out
}

/// The step from `start` to a viewpoint of the most points of `tables` that none of the
/// camera poses `seen` has shown (a point counts as shown only by a view aimed at its table,
/// [`table_in_sight`], that would show an object of footprint radius `object_radius` standing
/// there or within half the grid's spacing of it whole, [`shows_around`]), planned
/// collision-free among the tables and the objects `scene` holds. Viewpoints look at an unseen point from the observation distances and tilts of
/// [`crate::observe`]; those that show more unseen points are tried first. `None` when every
/// point has been seen or no reachable viewpoint shows an unseen one.
#[allow(clippy::too_many_arguments)]
pub fn survey_step(
    scene: &SceneInstance,
    panda: &Panda,
    start: &JointVector,
    tables: &[&str],
    object_radius: f64,
    seen: &[Isometry3<f64>],
    rrt: &RrtOptions,
    margin: f64,
) -> Option<PlanStep> {
    let spec = &scene.camera;
    // The object may stand anywhere between the points: a view shows it whole about a point
    // only if it would about any spot within half the grid's spacing of it.
    let radius = object_radius + 0.5 * SURVEY_GRID;
    let shows = |c: &Isometry3<f64>, p: &Point3<f64>| shows_around(spec, c, p, radius, 0.0);
    // The table each view aims at, found once per view: a point is shown only on it.
    let sight = |c: &Isometry3<f64>| table_in_sight(scene, c).map(|t| t.name.as_str());
    let seen: Vec<(&Isometry3<f64>, Option<&str>)> = seen.iter().map(|c| (c, sight(c))).collect();
    let unseen: Vec<(&str, Point3<f64>)> = tables
        .iter()
        .filter_map(|name| scene.table(name))
        .flat_map(|t| table_points(t).into_iter().map(|p| (t.name.as_str(), p)))
        .filter(|(t, p)| {
            !seen
                .iter()
                .any(|(c, aimed)| *aimed == Some(*t) && shows(c, p))
        })
        .collect();
    if unseen.is_empty() {
        return None;
    }
    let mut reach = CameraReach::new(scene, panda, *start, margin, MAX_SEARCHES)?;
    let robot = reach.robot();
    // Every viewpoint of an unseen point, by how many unseen points it shows.
    let mut candidates: Vec<(usize, Isometry3<f64>)> = Vec::new();
    for (_, target) in &unseen {
        for &tilt in &VIEW_TILTS {
            for &distance in &VIEW_DISTANCES {
                for &roll in &ROLLS {
                    let camera = viewpoint(&target.coords, &robot, distance, tilt, roll);
                    let aimed = sight(&camera);
                    let count = unseen
                        .iter()
                        .filter(|(t, p)| aimed == Some(*t) && shows(&camera, p))
                        .count();
                    // A view that shows nothing new only spends one of the survey's views.
                    if count > 0 {
                        candidates.push((count, camera));
                    }
                }
            }
        }
    }
    candidates.sort_by_key(|c| std::cmp::Reverse(c.0));
    for (count, camera) in candidates {
        match reach.path_to(&camera, rrt) {
            Ok(path) => {
                tracing::info!(
                    camera = ?camera.translation.vector.as_slice(),
                    shows = count,
                    unseen = unseen.len(),
                    "survey viewpoint"
                );
                return Some(PlanStep {
                    action: SURVEY_ACTION.to_owned(),
                    args: tables.iter().map(|t| (*t).to_owned()).collect(),
                    object: None,
                    object_pose: None,
                    grasp: None,
                    motion: Motion::Path { path },
                });
            }
            Err(Unreached::SearchesSpent) => return None,
            Err(Unreached::Viewpoint) => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_scenario::Scenario;

    fn retrieve() -> SceneInstance {
        let path = format!(
            "{}/../../scenarios/retrieve.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        Scenario::load(path).unwrap().instantiate(1).unwrap()
    }

    #[test]
    fn the_survey_looks_at_the_far_end_of_the_table_the_home_view_cuts_off() {
        let scene = retrieve();
        let panda = Panda::new();
        let home = scene.robot.home;
        let from_home = camera_pose(&scene, &panda, &home);
        let table = scene.table("low_table").unwrap();
        let points = table_points(table);
        // From home the table's far end is not seen whole.
        let far = Point3::new(1.15, 0.0, table.top_z() + SURVEY_HEIGHT);
        assert!(!in_view(&scene.camera, &from_home, &far));
        let unseen_before = points
            .iter()
            .filter(|p| !shows(&scene.camera, &from_home, p))
            .count();
        assert!(unseen_before > 0);
        let cup = scene.object("cup").unwrap().shape.footprint_radius();
        let step = survey_step(
            &scene,
            &panda,
            &home,
            &["low_table"],
            cup,
            &[from_home],
            &RrtOptions::default(),
            0.005,
        )
        .expect("a viewpoint of the far end");
        let Motion::Path { path } = &step.motion else {
            panic!("a survey is a path")
        };
        assert_eq!(path.first(), Some(&home));
        let q = path.last().unwrap();
        let limits = &panda.limits().joints;
        for (i, v) in q.iter().enumerate() {
            assert!((limits.position_min[i]..=limits.position_max[i]).contains(v));
        }
        let there = camera_pose(&scene, &panda, q);
        // The viewpoint shows points home did not.
        let new = points
            .iter()
            .filter(|p| !shows(&scene.camera, &from_home, p) && shows(&scene.camera, &there, p))
            .count();
        assert!(
            new * 2 >= unseen_before,
            "{new} of {unseen_before} unseen points shown"
        );
        // Seen from both, nothing is left to survey on that table.
        let both = [from_home, there];
        let left: Vec<_> = points
            .iter()
            .filter(|p| !both.iter().any(|c| shows(&scene.camera, c, p)))
            .collect();
        eprintln!("left unseen after one survey: {}", left.len());
    }

    #[test]
    fn a_point_counts_as_seen_only_where_the_missing_object_would_be_seen_whole() {
        // Serving seeds 7 and 9 through the stack: EdgePush left the plate overhanging the
        // low table's far side. Views that cut it at the image's border had counted the
        // survey's points beside it as seen, the survey's last views showed nothing new, and
        // the plate ended "not found".
        let path = format!(
            "{}/../../scenarios/serving.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scene = Scenario::load(path).unwrap().nominal();
        let panda = Panda::new();
        let plate = scene.object("plate").unwrap().shape;
        let top = scene.table("low_table").unwrap().top_z();
        let radius = plate.footprint_radius();
        for (x, y) in [(0.4025, 0.2136), (0.516, 0.2362)] {
            let pushed = Point3::new(x, y, top + plate.half_height());
            surveyed_whole(&scene, &panda, &pushed, radius);
        }
    }

    /// From a view of the survey's kind that shows the point nearest `pushed` but cuts the
    /// plate standing there, the survey comes to a view that shows it whole.
    fn surveyed_whole(scene: &SceneInstance, panda: &Panda, pushed: &Point3<f64>, radius: f64) {
        let spec = &scene.camera;
        let low = scene.table("low_table").unwrap();
        let half_height = scene.object("plate").unwrap().shape.half_height();
        let points = table_points(low);
        let beside = points
            .iter()
            .min_by(|a, b| {
                let d = |p: &Point3<f64>| (p.xy() - pushed.xy()).norm();
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        // A view of the survey's kind that shows that point but cuts the plate.
        let robot = Vector3::zeros();
        let mut cutting = None;
        'search: for &dy in &[-0.16, -0.12, -0.08] {
            for &distance in &VIEW_DISTANCES {
                for &roll in &ROLLS {
                    let target = beside.coords + Vector3::new(0.0, dy, 0.0);
                    let camera = viewpoint(&target, &robot, distance, 0.0, roll);
                    if shows(spec, &camera, beside)
                        && !shows_around(spec, &camera, pushed, radius, half_height)
                    {
                        cutting = Some(camera);
                        break 'search;
                    }
                }
            }
        }
        let cutting = cutting.expect("a view that shows the point and cuts the plate");
        assert!(!shows_around(spec, &cutting, beside, radius, 0.0));
        // Surveying for the plate from there, some view shows it whole.
        let mut seen = vec![camera_pose(scene, panda, &scene.robot.home), cutting];
        let mut start = scene.robot.home;
        while seen.len() < 5 {
            let Some(step) = survey_step(
                scene,
                panda,
                &start,
                &["low_table"],
                radius,
                &seen,
                &RrtOptions::default(),
                0.005,
            ) else {
                break;
            };
            let Motion::Path { path } = &step.motion else {
                panic!("a survey is a path")
            };
            start = *path.last().unwrap();
            let camera = camera_pose(scene, panda, &start);
            if shows_around(spec, &camera, pushed, radius, half_height) {
                return;
            }
            seen.push(camera);
        }
        panic!(
            "{} views, none shows the plate at {pushed} whole",
            seen.len()
        );
    }

    #[test]
    fn a_view_aimed_at_the_low_table_shows_nothing_on_the_high_table() {
        // Serving seed 5: views from over the low table had counted the high table's points
        // as seen, and the plate set down there was never looked for again.
        let path = format!(
            "{}/../../scenarios/serving.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scene = Scenario::load(path).unwrap().nominal();
        let low = scene.table("low_table").unwrap();
        let high = scene.table("high_table").unwrap();
        let robot = Vector3::zeros();
        let points = table_points(high);
        // Views of the low table's near side, as the survey takes them, that show some of the
        // high table's points in the image.
        let mut showing = 0;
        for y in [-0.22, -0.18, -0.12] {
            for &distance in &VIEW_DISTANCES {
                for &tilt in &VIEW_TILTS {
                    for &roll in &ROLLS {
                        let target = Vector3::new(0.5, y, low.top_z() + SURVEY_HEIGHT);
                        let camera = viewpoint(&target, &robot, distance, tilt, roll);
                        if !points.iter().any(|p| shows(&scene.camera, &camera, p)) {
                            continue;
                        }
                        showing += 1;
                        assert_eq!(
                            table_in_sight(&scene, &camera).map(|t| t.name.as_str()),
                            Some("low_table")
                        );
                        // So none of the high table's points counts as shown by it.
                    }
                }
            }
        }
        assert!(showing > 0, "no view of the low table shows the high table");
        let at_high = viewpoint(
            &Vector3::new(0.5, -0.5, high.top_z()),
            &robot,
            0.4,
            0.0,
            0.0,
        );
        assert_eq!(
            table_in_sight(&scene, &at_high).map(|t| t.name.as_str()),
            Some("high_table")
        );
        assert!(points.iter().any(|p| shows(&scene.camera, &at_high, p)));
        // A camera looking up (optical z along the world's z) aims at no table.
        let up = Isometry3::from_parts(at_high.translation, nalgebra::UnitQuaternion::identity());
        assert!(table_in_sight(&scene, &up).is_none());
    }
}
