//! The motion that ends a plan at a viewpoint of what it changed: the in-hand camera looking at
//! the last object placed from a distance the D435 measures well (straight from above where
//! the arm reaches, else tilted toward the robot), so that the scene estimate taken after the
//! plan (the goal check, an Observe) sees the object whole on its table. Where the hand lets
//! go, the camera is a few centimetres from the object: its depth is mostly missing or all of
//! one surface, and perception cannot tell the table there.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use orl_motion::{CollisionOptions, CollisionWorld, RrtOptions, rrt_connect};
use orl_robot_model::{IkOptions, JointVector, Panda};
use orl_scenario::SceneInstance;

use crate::plan::{Motion, Plan, PlanStep};
use crate::streams::StreamSettings;

/// Distances of the camera from the object's centre tried in turn, m: the first gives the
/// widest view of the table around it; nearer ones reach objects far out.
pub const VIEW_DISTANCES: [f64; 4] = [0.45, 0.38, 0.32, 0.26];

/// Tilts of the line of sight from the vertical, toward the robot, tried in turn, rad: from
/// above first (the table all around the object), then leaning back for objects far out.
pub const VIEW_TILTS: [f64; 4] = [0.0, 0.35, 0.6, 0.85];

/// Most motion searches toward free viewpoints before the step is given up.
const MAX_SEARCHES: usize = 4;

/// Rolls about the line of sight tried for a reachable wrist, rad.
pub(crate) const ROLLS: [f64; 8] = [
    0.0,
    0.5,
    -0.5,
    1.0,
    -1.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::PI,
];

/// Camera poses (optical z forward) looking at `target` from `distance`, the line of sight
/// tilted by `tilt` from the vertical toward `toward` (the robot's base), rolled by `roll`.
pub(crate) fn viewpoint(
    target: &Vector3<f64>,
    toward: &Vector3<f64>,
    distance: f64,
    tilt: f64,
    roll: f64,
) -> Isometry3<f64> {
    let mut back = toward - target;
    back.z = 0.0;
    let back = back.try_normalize(1e-9).unwrap_or_else(Vector3::x);
    let up = Vector3::z();
    // From the target to the camera.
    let out = up * tilt.cos() + back * tilt.sin();
    let forward = -out;
    // Any vector off the line of sight fixes the frame; the roll turns it about that line.
    let side = up.cross(&back);
    let look = UnitQuaternion::face_towards(&forward, &side);
    Isometry3::from_parts(
        Translation3::from(target + out * distance),
        look * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll),
    )
}

/// Farthest the line of sight aims from the object toward the middle of its table, m.
pub const VIEW_TOWARD_TABLE: f64 = 0.12;

/// Share of the camera's narrower half field of view the aimed-off object stays within.
const VIEW_KEEP: f64 = 0.8;

/// Where the camera aims from `distance`: at the object, moved toward the middle of the table
/// it stands on by up to [`VIEW_TOWARD_TABLE`], and only so far that the whole object stays
/// within [`VIEW_KEEP`] of the narrower half of the view (near viewpoints see little). An
/// object placed at a table's side (a plate held by its rim) would otherwise share the view
/// with the surface below that side, and perception takes the plane with most support in
/// the middle of the view for the table.
fn view_target(
    scene: &SceneInstance,
    object: &str,
    position: Vector3<f64>,
    distance: f64,
) -> Vector3<f64> {
    let Some(o) = scene.object(object) else {
        return position;
    };
    let Some(table) = scene.table(&o.support) else {
        return position;
    };
    let mut toward = table.pose.translation.vector - position;
    toward.z = 0.0;
    let d = toward.norm();
    let c = &scene.camera;
    let half_view = (0.5 * f64::from(c.width) / c.fx).min(0.5 * f64::from(c.height) / c.fy);
    let room = VIEW_KEEP * half_view * distance - o.shape.footprint_radius();
    let shift = d.min(VIEW_TOWARD_TABLE).min(room.max(0.0));
    if d < 1e-9 || shift <= 0.0 {
        return position;
    }
    position + toward * (shift / d)
}

/// Least share of the view's middle (the central half of the image each way) over the
/// object's table for a viewpoint to be preferred.
const MIN_TABLE_SHARE: f64 = 0.5;

/// Share of the middle of the view from `camera` (optical frame: z forward, x right, y
/// down) that falls on `table`'s top where the object (at `object`, footprint radius
/// `footprint`) does not hide it: rays through a grid over the central half of the image
/// each way, met with the top's plane.
fn table_share(
    table: &orl_scenario::Table,
    camera: &Isometry3<f64>,
    spec: &orl_scenario::CameraSpec,
    object: &Vector3<f64>,
    footprint: f64,
) -> f64 {
    const GRID: usize = 8;
    let top = table.top_z();
    let (w, h) = (f64::from(spec.width), f64::from(spec.height));
    let origin = camera.translation.vector;
    let mut on = 0;
    for i in 0..GRID {
        for j in 0..GRID {
            let u = w * (0.25 + 0.5 * (i as f64 + 0.5) / GRID as f64);
            let v = h * (0.25 + 0.5 * (j as f64 + 0.5) / GRID as f64);
            let ray = camera.rotation
                * Vector3::new((u - spec.cx) / spec.fx, (v - spec.cy) / spec.fy, 1.0);
            if ray.z >= -1e-9 {
                continue;
            }
            let p = origin + ray * ((top - origin.z) / ray.z);
            if table.covers_xy(p.x, p.y, 0.0) && (p - object).xy().norm() > footprint {
                on += 1;
            }
        }
    }
    on as f64 / (GRID * GRID) as f64
}

/// Name of the step in a plan.
pub const OBSERVE_ACTION: &str = "observe";

/// The objects the goal of `scene` puts on `table` (its `on` facts), where `scene` has them
/// when they stand there.
fn goal_objects_on<'s>(scene: &'s SceneInstance, table: &str) -> Vec<&'s orl_scenario::Object> {
    // A goal surface is a table or a region of one (multi-retrieve's cups go to a region of
    // the back table, and the first cup placed had been left out of the view of the second).
    let on_table = |surface: &String| {
        surface == table || scene.region(surface).is_some_and(|r| r.table == table)
    };
    scene
        .goal
        .iter()
        .filter(|f| f.predicate == "on" && f.args.get(1).is_some_and(on_table))
        .filter_map(|f| f.args.first().and_then(|o| scene.object(o)))
        .filter(|o| o.support == table)
        .collect()
}

/// True when the camera at `camera` shows object `o` whole: its centre and the rim of its
/// top clear of the image's border and within the survey's range
/// ([`crate::survey::shows_around`]).
fn shows_whole(
    spec: &orl_scenario::CameraSpec,
    camera: &Isometry3<f64>,
    o: &orl_scenario::Object,
) -> bool {
    let centre = nalgebra::Point3::from(o.pose.translation.vector);
    crate::survey::shows_around(
        spec,
        camera,
        &centre,
        o.shape.footprint_radius(),
        o.shape.half_height(),
    )
}

/// The step from the end of `plan` to a viewpoint above the last object it placed, planned
/// collision-free among the tables and the objects where the plan leaves them. `None` when
/// the plan places nothing or no viewpoint is reachable (the plan is then run without it).
pub fn observation_step(
    scene: &SceneInstance,
    panda: &Panda,
    plan: &Plan,
    rrt: &RrtOptions,
    margin: f64,
) -> Option<PlanStep> {
    let placed = plan.steps.iter().rev().find(|s| s.action == "place")?;
    let object = placed.object.clone()?;
    let (position, _) = placed.object_pose?;
    let after = plan.scene_after(scene).ok()?;
    let start = after.robot.home;
    let position = Vector3::from(position);
    let mut reach = CameraReach::new(&after, panda, start, margin, MAX_SEARCHES)?;
    let robot = reach.robot();
    let table = after.object(&object).and_then(|o| after.table(&o.support));
    // The goal's other objects on the same table: the goal is checked on the estimate taken
    // from this viewpoint, and serving's plate, placed by an earlier part of the run, had
    // been left out of the view of the cup placed beside it.
    let also: Vec<&orl_scenario::Object> = table
        .map(|t| goal_objects_on(&after, &t.name))
        .unwrap_or_default()
        .into_iter()
        .filter(|o| o.name != object)
        .collect();
    // What a view of the first kind must show whole: the placed object and those.
    let shown: Vec<&orl_scenario::Object> = after
        .object(&object)
        .into_iter()
        .chain(also.iter().copied())
        .collect();
    let aim_all = (!also.is_empty()).then(|| {
        let sum = also
            .iter()
            .fold(position, |acc, o| acc + o.pose.translation.vector);
        sum / (also.len() + 1) as f64
    });
    // Viewpoints that show the goal's other objects on this table whole come first (aimed
    // between them and the object), then those whose view's middle is mostly the object's
    // table (perception takes the plane with most support there for the table), then any
    // view of the object.
    let candidates = [(true, true), (false, true), (false, false)]
        .into_iter()
        .filter(|(all, _)| !all || aim_all.is_some())
        .flat_map(|(all, mostly_table)| {
            VIEW_TILTS.iter().flat_map(move |&tilt| {
                VIEW_DISTANCES.iter().flat_map(move |&d| {
                    ROLLS
                        .iter()
                        .map(move |&roll| (all, mostly_table, tilt, d, roll))
                })
            })
        });
    let footprint = after
        .object(&object)
        .map_or(0.0, |o| o.shape.footprint_radius());
    for (all, mostly_table, tilt, distance, roll) in candidates {
        let target = match (all, aim_all) {
            (true, Some(aim)) => aim,
            _ => view_target(&after, &object, position, distance),
        };
        let camera = viewpoint(&target, &robot, distance, tilt, roll);
        if all {
            let whole = shown.iter().all(|o| shows_whole(&scene.camera, &camera, o));
            let on_table = crate::survey::table_in_sight(&after, &camera)
                .zip(table)
                .is_some_and(|(seen, t)| seen.name == t.name);
            if !(whole && on_table) {
                continue;
            }
        }
        let share = table.map_or(1.0, |t| {
            table_share(t, &camera, &scene.camera, &position, footprint)
        });
        if !all && mostly_table != (share >= MIN_TABLE_SHARE) {
            continue;
        }
        match reach.path_to(&camera, rrt) {
            Ok(path) => {
                tracing::debug!(
                    %object,
                    target = ?target.as_slice(),
                    camera = ?camera.translation.vector.as_slice(),
                    distance,
                    tilt,
                    roll,
                    "viewpoint after the plan"
                );
                return Some(PlanStep {
                    action: OBSERVE_ACTION.to_owned(),
                    args: vec![object.clone()],
                    object: Some(object),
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

/// Moves the in-hand camera from `start` to viewpoints, collision-free among the tables and
/// objects of a scene (the observation after a plan, the survey before one), within a budget
/// of motion searches: a free viewpoint the RRT cannot reach in its time is rare, and a few
/// such searches bound a step's time.
pub(crate) struct CameraReach<'a> {
    panda: &'a Panda,
    world: CollisionWorld,
    start: JointVector,
    base: Isometry3<f64>,
    /// From the camera's optical frame to the TCP.
    camera_to_tcp: Isometry3<f64>,
    ik: IkOptions,
    searches_left: usize,
}

/// Why [`CameraReach::path_to`] gave no path.
pub(crate) enum Unreached {
    /// No free configuration puts the camera there, or none the RRT joined to the start.
    Viewpoint,
    /// The budget of motion searches is spent: give up on every viewpoint.
    SearchesSpent,
}

impl<'a> CameraReach<'a> {
    /// `None` when the scene's collision world cannot be built.
    pub(crate) fn new(
        scene: &SceneInstance,
        panda: &'a Panda,
        start: JointVector,
        margin: f64,
        max_searches: usize,
    ) -> Option<Self> {
        let world = CollisionWorld::from_scene(
            scene,
            panda,
            &CollisionOptions {
                margin,
                finger: Some(panda.limits().gripper.finger_max),
                ..CollisionOptions::default()
            },
        )
        .ok()?;
        let hand_to_tcp = panda.link_poses(&start).hand().inverse() * panda.tcp_pose(&start);
        Some(Self {
            panda,
            world,
            start,
            base: scene.robot.base,
            camera_to_tcp: scene.camera.mount.isometry().inverse() * hand_to_tcp,
            ik: IkOptions::analytic_near(start, 4),
            searches_left: max_searches,
        })
    }

    /// Where the robot's base stands: viewpoints look at their target from its side.
    pub(crate) fn robot(&self) -> Vector3<f64> {
        self.base.translation.vector
    }

    /// A path from the start to a configuration that puts the camera at `camera`.
    pub(crate) fn path_to(
        &mut self,
        camera: &Isometry3<f64>,
        rrt: &RrtOptions,
    ) -> Result<Vec<JointVector>, Unreached> {
        let tcp = camera * self.camera_to_tcp;
        let Ok(solutions) = self
            .panda
            .inverse_kinematics(&(self.base.inverse() * tcp), &self.ik)
        else {
            return Err(Unreached::Viewpoint);
        };
        for goal in solutions.into_iter().filter(|q| self.world.is_free(q)) {
            if self.searches_left == 0 {
                return Err(Unreached::SearchesSpent);
            }
            self.searches_left -= 1;
            if let Ok(path) = rrt_connect(&self.world, &self.start, &goal, rrt) {
                return Ok(path.waypoints);
            }
        }
        Err(Unreached::Viewpoint)
    }
}

/// Appends [`observation_step`] to `plan` with the streams' motion settings: what `orl plan`
/// prints and the planner sends is the plan that is run. False (plan unchanged) without one.
pub fn end_with_observation(
    scene: &SceneInstance,
    panda: &Panda,
    plan: &mut Plan,
    settings: &StreamSettings,
) -> bool {
    match observation_step(scene, panda, plan, &settings.rrt, settings.margin) {
        Some(step) => {
            plan.steps.push(step);
            true
        }
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::{PlanningOptions, plan_scene};
    use orl_scenario::Scenario;

    #[test]
    fn a_pick_place_plan_ends_with_the_camera_above_the_placed_cup() {
        let path = format!(
            "{}/../../scenarios/pick-place.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scenario = Scenario::load(path).unwrap();
        let panda = Panda::new();
        for seed in [2, 3, 4] {
            let scene = scenario.instantiate(seed).unwrap();
            let plan = plan_scene(&scene, &panda, &PlanningOptions::default()).unwrap();
            let step = observation_step(&scene, &panda, &plan, &RrtOptions::default(), 0.005)
                .unwrap_or_else(|| panic!("seed {seed}: no viewpoint"));
            let Motion::Path { path } = &step.motion else {
                panic!("an observation is a path")
            };
            let after = plan.scene_after(&scene).unwrap();
            assert_eq!(path.first(), Some(&after.robot.home));
            // The camera ends looking at the cup where the plan put it (moved toward the
            // middle of its table by at most VIEW_TOWARD_TABLE), from above it.
            let q = path.last().unwrap();
            let camera =
                scene.robot.base * panda.link_poses(q).hand() * scene.camera.mount.isometry();
            let placed = plan
                .steps
                .iter()
                .rev()
                .find(|s| s.action == "place")
                .unwrap();
            let cup = Vector3::from(placed.object_pose.unwrap().0);
            // The distance the viewpoint was taken from: the one whose aim it is that far from.
            let aim = VIEW_DISTANCES
                .iter()
                .map(|&d| (d, view_target(&after, "cup", cup, d)))
                .find(|(d, aim)| ((aim - camera.translation.vector).norm() - d).abs() < 1e-6)
                .map(|(_, aim)| aim)
                .unwrap_or_else(|| panic!("seed {seed}: the camera is at no view distance"));
            assert!((aim - cup).norm() <= VIEW_TOWARD_TABLE + 1e-9);
            let to_cup = aim - camera.translation.vector;
            let forward = camera.rotation * Vector3::z();
            assert!(
                forward.dot(&to_cup.normalize()) > 0.9999,
                "seed {seed}: {forward:?}"
            );
            let d = to_cup.norm();
            assert!((VIEW_DISTANCES[3] - 1e-6..=VIEW_DISTANCES[0] + 1e-6).contains(&d));
            assert!(forward.z < -0.6, "seed {seed}: looking along {forward:?}");
        }
        // A viewpoint, from the vertical to leaning back toward the robot, looks at its target.
        let target = Vector3::new(0.8, 0.3, 0.43);
        let robot = Vector3::zeros();
        for tilt in VIEW_TILTS {
            for roll in ROLLS {
                let v = viewpoint(&target, &robot, 0.4, tilt, roll);
                let forward = v.rotation * Vector3::z();
                let to = (target - v.translation.vector).normalize();
                assert!(forward.dot(&to) > 1.0 - 1e-9, "{tilt} {roll}: {forward:?}");
                assert!(((target - v.translation.vector).norm() - 0.4).abs() < 1e-9);
                // Leaning back puts the camera nearer the robot than the target is.
                let (c, t) = (v.translation.vector.xy().norm(), target.xy().norm());
                assert!(tilt == 0.0 || c < t, "{tilt}: camera {c} target {t}");
            }
        }
    }

    #[test]
    fn the_view_after_the_last_place_shows_the_goals_other_object_on_that_table() {
        // Serving: the plate already on the high table (an earlier part of the run), the cup
        // carried there last; the goal is checked on the estimate from this view.
        let path = format!(
            "{}/../../scenarios/serving.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scenario = Scenario::load(path).unwrap();
        let panda = Panda::new();
        let mut scene = scenario.nominal();
        let top = scene.table("high_table").unwrap().top_z();
        let low = scene.table("low_table").unwrap().top_z();
        {
            let plate = scene
                .objects
                .iter_mut()
                .find(|o| o.name == "plate")
                .unwrap();
            plate.pose = Isometry3::translation(0.27, -0.53, top + 0.015);
            plate.support = "high_table".into();
            let cup = scene.objects.iter_mut().find(|o| o.name == "cup").unwrap();
            cup.pose = Isometry3::translation(0.6, 0.05, low + 0.03);
        }
        let plan = plan_scene(&scene, &panda, &PlanningOptions::default()).unwrap();
        let step = observation_step(&scene, &panda, &plan, &RrtOptions::default(), 0.005)
            .expect("a viewpoint");
        let Motion::Path { path } = &step.motion else {
            panic!("an observation is a path")
        };
        let q = path.last().unwrap();
        let camera = scene.robot.base * panda.link_poses(q).hand() * scene.camera.mount.isometry();
        let after = plan.scene_after(&scene).unwrap();
        for name in ["plate", "cup"] {
            let o = after.object(name).unwrap();
            assert_eq!(o.support, "high_table", "{name}");
            assert!(
                shows_whole(&scene.camera, &camera, o),
                "{name} not shown whole"
            );
        }
        assert_eq!(
            crate::survey::table_in_sight(&after, &camera).map(|t| t.name.as_str()),
            Some("high_table")
        );
    }

    #[test]
    fn a_goal_region_counts_for_its_table_in_what_the_closing_view_shows() {
        // Multi-retrieve's goal puts both cups in a region of the back table. In seed 5
        // through the stack the closing view was aimed at the second cup alone (a region was
        // not taken for its table), and the goal check missed the first, 0.26 m from it.
        let path = format!(
            "{}/../../scenarios/multi-retrieve.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scenario = Scenario::load(path).unwrap();
        let mut scene = scenario.nominal();
        let back = scene.table("back_table").unwrap().top_z();
        for (name, y) in [("cup1", -0.156), ("cup2", 0.096)] {
            let o = scene.objects.iter_mut().find(|o| o.name == name).unwrap();
            o.pose = Isometry3::translation(-0.45, y, back + 0.03);
            o.support = "back_table".into();
        }
        let names: Vec<&str> = goal_objects_on(&scene, "back_table")
            .iter()
            .map(|o| o.name.as_str())
            .collect();
        assert_eq!(names, ["cup1", "cup2"]);
        assert!(goal_objects_on(&scene, "low_table").is_empty());
    }
}
