//! Plan refinement (paper, III-E): after a skill and its observe, what follows is grounded
//! again from what was seen. First the motions: the same actions, the same grasps and
//! placements, each pick's configuration solved again where the object is seen and every
//! motion planned again among the objects where they are. Where that fails (the object came
//! to rest where no grasp of the plan reaches it), the task itself is planned again from the
//! observed scene and the arm's configuration, a bounded number of times, each failure kept
//! with its cause.

use std::sync::Arc;

use nalgebra::Isometry3;
use orl_motion::rrt_connect;
use orl_robot_model::{JointVector, Panda};
use orl_scenario::SceneInstance;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::plan::{HandAction, Motion, Plan, PlanStep, pose_parts};
use crate::solve::{PlanningError, PlanningOptions, plan_scene};
use crate::streams::SceneGeometry;

/// Placements drawn for a place whose pick changed grasp, as many as a `sample-edge-pose`
/// call's draws times the calls a plan's search makes of it (about five).
const PLACEMENT_DRAWS: usize = 100;

/// What the camera saw after a skill, and where the arm is.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Objects and their observed poses (the others are taken where the plan had them).
    pub poses: Vec<(String, Isometry3<f64>)>,
    /// The arm's configuration now.
    pub configuration: JointVector,
}

/// How a refinement came about.
#[derive(Debug, Clone, PartialEq)]
pub enum Refinement {
    /// The plan's actions kept, their motions planned again.
    Motions,
    /// The task planned again from the observed scene, at the given try.
    Task { attempt: usize },
}

/// The steps to run after an observe, and how they were found.
#[derive(Debug, Clone)]
pub struct Refined {
    pub steps: Vec<PlanStep>,
    pub how: Refinement,
    /// Each try that failed before, with its cause.
    pub failures: Vec<String>,
}

/// Why nothing could be refined.
#[derive(Debug, thiserror::Error)]
#[error("no refinement after the observe: {}", failures.join("; "))]
pub struct RefineError {
    pub failures: Vec<String>,
}

/// The scene as planned up to the observe, with the observed poses in.
fn observed_scene(scene: &SceneInstance, observation: &Observation) -> SceneInstance {
    let mut now = scene.clone();
    for (name, pose) in &observation.poses {
        if let Some(o) = now.objects.iter_mut().find(|o| &o.name == name) {
            o.pose = *pose;
        }
    }
    now.robot.home = observation.configuration;
    now
}

/// Grounds `following` (the steps after an observe, up to the next skill) again from
/// `observation`: the motions first, else the task from the observed scene
/// (`max_task_tries` times, seeds `options.seed + 1 ..`). `scene` holds the objects where the
/// plan has them at the observe (the goal, tables and shapes as planned).
pub fn refine(
    scene: &SceneInstance,
    panda: &Panda,
    following: &[PlanStep],
    observation: &Observation,
    options: &PlanningOptions,
    max_task_tries: usize,
) -> Result<Refined, RefineError> {
    let now = observed_scene(scene, observation);
    let mut failures = Vec::new();
    match refine_motions(&now, panda, following, observation, options) {
        Ok(steps) => {
            return Ok(Refined {
                steps,
                how: Refinement::Motions,
                failures,
            });
        }
        Err(cause) => {
            tracing::info!(%cause, "motion refinement failed; planning the task again");
            failures.push(format!("motions: {cause}"));
        }
    }
    for attempt in 1..=max_task_tries {
        let options = PlanningOptions {
            seed: options.seed + attempt as u64,
            ..options.clone()
        };
        match plan_scene(&now, panda, &options) {
            Ok(plan) => {
                return Ok(Refined {
                    steps: plan.steps,
                    how: Refinement::Task { attempt },
                    failures,
                });
            }
            Err(e) => {
                tracing::info!(attempt, cause = %e, "task replan failed");
                failures.push(format!("task, try {attempt}: {e}"));
            }
        }
    }
    Err(RefineError { failures })
}

/// What HB and SB run after a skill (they observe nothing): `following`, the steps as they
/// were planned, with their motions grounded again from `configuration`, where the arm is (a
/// skill's steps end at home, not where the plan left the arm before the skill: after a
/// survey, the survey's viewpoint), among the objects where `assumed` has them (the scene the
/// plan expects after the skill; nothing is looked at).
pub fn from_where_the_arm_is(
    assumed: &SceneInstance,
    panda: &Panda,
    following: &[PlanStep],
    configuration: JointVector,
    options: &PlanningOptions,
) -> Result<Vec<PlanStep>, RefineError> {
    let observation = Observation {
        poses: Vec::new(),
        configuration,
    };
    let now = observed_scene(assumed, &observation);
    refine_motions(&now, panda, following, &observation, options).map_err(|cause| RefineError {
        failures: vec![format!("motions from where the arm is: {cause}")],
    })
}

/// The same actions with their configurations and motions grounded again.
fn refine_motions(
    now: &SceneInstance,
    panda: &Panda,
    following: &[PlanStep],
    observation: &Observation,
    options: &PlanningOptions,
) -> Result<Vec<PlanStep>, String> {
    let geometry = Arc::new(
        SceneGeometry::new(now, panda.clone(), options.streams.clone())
            .map_err(|e| format!("collision world: {e}"))?,
    );
    // Where each object is as the steps go; what the hand holds.
    let mut poses: Vec<(String, Isometry3<f64>)> = now
        .objects
        .iter()
        .map(|o| (o.name.clone(), o.pose))
        .collect();
    let mut held: Option<(String, orl_grasps::Grasp)> = None;
    let mut q = observation.configuration;
    let mut out = Vec::new();
    let mut i = 0;
    while i < following.len() {
        let step = &following[i];
        match (&step.motion, step.action.as_str()) {
            // A later skill or observe: refined after its own observe.
            (Motion::Skill(_) | Motion::Observe, _) => {
                out.extend(following[i..].iter().cloned());
                return Ok(out);
            }
            // A motion to a pick or place: grounded with the approach it leads to. (One to a
            // skill's start is any other path, below: the skill starts where the arm is.)
            (Motion::Path { .. }, "move_free" | "move_holding")
                if following
                    .get(i + 1)
                    .is_none_or(|n| matches!(n.motion, Motion::Approach { .. })) =>
            {
                let Some(next) = following.get(i + 1) else {
                    return Err(format!("step {i} ({}) ends the plan", step.action));
                };
                let (grounded, start) =
                    ground_approach(&geometry, next, &poses, &held, i + 1, options.seed)?;
                let others: Vec<(String, Isometry3<f64>)> = poses
                    .iter()
                    .filter(|(n, _)| held.as_ref().is_none_or(|(h, _)| h != n))
                    .cloned()
                    .collect();
                let world = geometry
                    .world_with(
                        &others,
                        held.as_ref().map(|(o, g)| (o.as_str(), g)),
                        &[q, start],
                    )
                    .ok_or_else(|| format!("step {i}: no collision world for the motion"))?;
                let path = rrt_connect(&world, &q, &start, &options.streams.rrt)
                    .map_err(|e| format!("step {i} ({}): {e}", step.action))?;
                let mut moved = step.clone();
                moved.motion = Motion::Path {
                    path: path.waypoints,
                };
                out.push(moved);
                // The approach returns to where it started.
                q = start;
                apply(&grounded, &mut poses, &mut held);
                out.push(grounded);
                i += 2;
            }
            (Motion::Approach { .. }, _) => {
                let (grounded, start) =
                    ground_approach(&geometry, step, &poses, &held, i, options.seed)?;
                if orl_motion::joint_distance(&start, &q) > 1e-6 {
                    return Err(format!(
                        "step {i} ({}): the arm is not where its approach starts",
                        step.action
                    ));
                }
                apply(&grounded, &mut poses, &mut held);
                out.push(grounded);
                i += 1;
            }
            (Motion::Path { path }, _) => {
                // Any other path (the closing viewpoint): planned again from where the arm is.
                let Some(goal) = path.last() else {
                    i += 1;
                    continue;
                };
                let others: Vec<(String, Isometry3<f64>)> = poses.clone();
                let world = geometry
                    .world_with(&others, None, &[q, *goal])
                    .ok_or_else(|| format!("step {i}: no collision world"))?;
                let path = rrt_connect(&world, &q, goal, &options.streams.rrt)
                    .map_err(|e| format!("step {i} ({}): {e}", step.action))?;
                let mut moved = step.clone();
                moved.motion = Motion::Path {
                    path: path.waypoints,
                };
                out.push(moved);
                q = *goal;
                i += 1;
            }
        }
    }
    Ok(out)
}

/// A pick grounded where its object is now (the plan's grasp if it still works there, else
/// another grasp of the object, which its place then uses too), or a place at its planned
/// placement (solved again when its pick changed grasp), its approach checked against the
/// objects where they are now; and the configuration its approach starts from.
fn ground_approach(
    geometry: &SceneGeometry,
    step: &PlanStep,
    poses: &[(String, Isometry3<f64>)],
    held: &Option<(String, orl_grasps::Grasp)>,
    index: usize,
    seed: u64,
) -> Result<(PlanStep, JointVector), String> {
    let what = |m: &str| format!("step {index} ({}): {m}", step.action);
    let (Some(object), Some(planned), Motion::Approach { path, hand }) =
        (&step.object, &step.grasp, &step.motion)
    else {
        return Err(what("not a pick or place with its grasp"));
    };
    let pick = step.action == "pick";
    let pose = if pick {
        poses
            .iter()
            .find(|(n, _)| n == object)
            .map(|(_, p)| *p)
            .ok_or_else(|| what("its object is not in the scene"))?
    } else {
        step.object_isometry().ok_or_else(|| what("no placement"))?
    };
    let others: Vec<&(String, Isometry3<f64>)> = poses
        .iter()
        .filter(|(n, _)| n != object && held.as_ref().is_none_or(|(h, _)| h != n))
        .collect();
    let clear = |g: &orl_grasps::Grasp| {
        others
            .iter()
            .find(|(n, p)| !geometry.approach_clear(&pose, g, n, p))
            .map(|(n, _)| n.clone())
    };
    // A place keeps the grasp its object is held with.
    let in_hand = held.as_ref().filter(|(h, _)| h == object).map(|(_, g)| *g);
    if !pick && in_hand.is_none_or(|g| g == *planned) {
        if let Some(n) = clear(planned) {
            return Err(what(&format!("its approach meets `{n}` where it is now")));
        }
        let start = *path.first().ok_or_else(|| what("empty approach"))?;
        return Ok((step.clone(), start));
    }
    // The plan's grasp first, then the object's others (a pick only).
    let mut candidates = vec![in_hand.unwrap_or(*planned)];
    if pick && let Some(o) = geometry.scene.object(object) {
        candidates.extend(
            orl_grasps::grasps(&o.shape, &geometry.settings.hand)
                .into_iter()
                .filter(|g| g != planned),
        );
    }
    let mut why = Vec::new();
    for grasp in candidates {
        if let Some(n) = clear(&grasp) {
            why.push(format!("approach meets `{n}`"));
            continue;
        }
        let Some((start, trajectory)) = geometry
            .inverse_kinematics(&pose, &grasp)
            .into_iter()
            .next()
        else {
            why.push("no IK solution with a straight approach".into());
            continue;
        };
        let mut grounded = step.clone();
        grounded.object_pose = Some(pose_parts(&pose));
        grounded.grasp = Some(grasp);
        grounded.motion = Motion::Approach {
            path: trajectory.path,
            hand: match hand {
                HandAction::Grasp { .. } => HandAction::Grasp { width: grasp.width },
                other => *other,
            },
        };
        return Ok((grounded, start));
    }
    // A place whose pick changed grasp: the planned placement was the other grasp's (a
    // rim grasp puts the held side over the table's side); another on the same surface.
    if !pick && let Some(grasp) = in_hand {
        let shape = geometry.scene.object(object).map(|o| o.shape);
        let surface = geometry.surfaces.iter().find(|s| {
            shape.is_some_and(|shape| s.bears(&shape, &pose) || s.supports(&shape, &pose))
        });
        let others: Vec<(String, Isometry3<f64>)> = others.iter().map(|o| (*o).clone()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if let Some(surface) = surface
            && let Some((placed, start, trajectory)) =
                geometry.placement_for(object, &grasp, surface, &others, PLACEMENT_DRAWS, &mut rng)
        {
            let mut grounded = step.clone();
            grounded.object_pose = Some(pose_parts(&placed));
            grounded.grasp = Some(grasp);
            grounded.motion = Motion::Approach {
                path: trajectory.path,
                hand: *hand,
            };
            return Ok((grounded, start));
        }
        why.push(format!(
            "no placement on {} for that grasp in {PLACEMENT_DRAWS} draws",
            surface.map_or("its surface", |s| s.name.as_str())
        ));
    }
    why.dedup();
    let at = pose.translation.vector;
    Err(what(&format!(
        "no grasp works where the object is {} ({:.3}, {:.3}, {:.3}) ({})",
        if pick { "seen" } else { "to be placed" },
        at.x,
        at.y,
        at.z,
        why.join(", ")
    )))
}

/// The scene after `step`: a pick holds its object, a place puts it at its placement.
fn apply(
    step: &PlanStep,
    poses: &mut [(String, Isometry3<f64>)],
    held: &mut Option<(String, orl_grasps::Grasp)>,
) {
    let (Some(object), Some(grasp)) = (&step.object, &step.grasp) else {
        return;
    };
    if step.action == "pick" {
        *held = Some((object.clone(), *grasp));
    } else if step.action == "place" {
        *held = None;
        if let (Some(p), Some(entry)) = (
            step.object_isometry(),
            poses.iter_mut().find(|(n, _)| n == object),
        ) {
            entry.1 = p;
        }
    }
}

/// The steps of `plan` after its observe at `index` (and any observes right after it), up
/// to the end: what [`refine`] grounds again.
pub fn after_observes(plan: &Plan, index: usize) -> &[PlanStep] {
    let mut i = index;
    while plan
        .steps
        .get(i)
        .is_some_and(|s| matches!(s.motion, Motion::Observe))
    {
        i += 1;
    }
    &plan.steps[i.min(plan.steps.len())..]
}

impl From<RefineError> for PlanningError {
    fn from(e: RefineError) -> Self {
        PlanningError::Setup(e.to_string())
    }
}
