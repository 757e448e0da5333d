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
const ROLLS: [f64; 8] = [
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
fn viewpoint(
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

/// Where the camera aims: at the object, moved toward the middle of the table it stands on
/// by up to [`VIEW_TOWARD_TABLE`] (it stays well inside the D435's field of view). An object
/// placed at a table's side (a plate held by its rim) would otherwise share the view with the
/// surface below that side, and perception takes the largest plane in view for the table.
fn view_target(scene: &SceneInstance, object: &str, position: Vector3<f64>) -> Vector3<f64> {
    // The table under where the plan puts it (its support in the scene is where it started).
    let Some(o) = scene.object(object) else {
        return position;
    };
    let bottom = position.z - o.shape.half_height();
    let Some(table) = scene
        .tables
        .iter()
        .filter(|t| t.covers_xy(position.x, position.y, -o.shape.footprint_radius()))
        .min_by(|a, b| {
            (a.top_z() - bottom)
                .abs()
                .total_cmp(&(b.top_z() - bottom).abs())
        })
    else {
        return position;
    };
    let mut toward = table.pose.translation.vector - position;
    toward.z = 0.0;
    let d = toward.norm();
    if d < 1e-9 {
        return position;
    }
    position + toward * (d.min(VIEW_TOWARD_TABLE) / d)
}

/// Name of the step in a plan.
pub const OBSERVE_ACTION: &str = "observe";

/// Where each object is once `plan` has run: the scene's poses, then each place's.
fn final_scene(scene: &SceneInstance, plan: &Plan) -> SceneInstance {
    let mut after = scene.clone();
    for step in &plan.steps {
        if step.action != "place" {
            continue;
        }
        let (Some(name), Some(pose)) = (&step.object, step.object_isometry()) else {
            continue;
        };
        if let Some(o) = after.objects.iter_mut().find(|o| &o.name == name) {
            o.pose = pose;
        }
    }
    after
}

/// The configuration the plan leaves the arm in.
fn last_configuration(plan: &Plan) -> Option<JointVector> {
    plan.steps
        .last()
        .and_then(|s| s.motion.paths().last().and_then(|p| p.last().copied()))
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
    let start = last_configuration(plan)?;
    let after = final_scene(scene, plan);
    let target = view_target(&after, &object, Vector3::from(position));
    let world = CollisionWorld::from_scene(
        &after,
        panda,
        &CollisionOptions {
            margin,
            finger: Some(panda.limits().gripper.finger_max),
            ..CollisionOptions::default()
        },
    )
    .ok()?;
    let base = scene.robot.base;
    let mount = scene.camera.mount.isometry();
    let hand_to_tcp = panda.link_poses(&start).hand().inverse() * panda.tcp_pose(&start);
    let robot = base.translation.vector;
    let ik = IkOptions::analytic_near(start, 4);
    let candidates = VIEW_TILTS.iter().flat_map(|&tilt| {
        VIEW_DISTANCES
            .iter()
            .flat_map(move |&d| ROLLS.iter().map(move |&roll| (tilt, d, roll)))
    });
    // A free viewpoint whose motion the RRT cannot find in its time is rare; a few such
    // searches bound the whole step's time.
    let mut searches = 0;
    for (tilt, distance, roll) in candidates {
        let camera = viewpoint(&target, &robot, distance, tilt, roll);
        let tcp = camera * mount.inverse() * hand_to_tcp;
        let Ok(solutions) = panda.inverse_kinematics(&(base.inverse() * tcp), &ik) else {
            continue;
        };
        for goal in solutions.into_iter().filter(|q| world.is_free(q)) {
            if searches == MAX_SEARCHES {
                return None;
            }
            searches += 1;
            if let Ok(path) = rrt_connect(&world, &start, &goal, rrt) {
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
                    motion: Motion::Path {
                        path: path.waypoints,
                    },
                });
            }
        }
    }
    None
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
            assert_eq!(path.first(), last_configuration(&plan).as_ref());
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
            let aim = view_target(&final_scene(&scene, &plan), "cup", cup);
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
}
