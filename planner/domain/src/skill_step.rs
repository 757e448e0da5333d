//! One step of a learned skill in execution, closed loop (paper, III-A): π's action on the
//! scene as perception sees it now, turned into the joint paths the executive runs. The
//! caller asks again after each step, from a fresh estimate, until the step reports the
//! skill's effect reached (the next action's predicate holds where the object is seen) or
//! the skill's step budget is spent.
//!
//! EdgePush's step is the motion the training environment's arm mode makes (bundle's
//! `[motion]`): fingers closed, a transit clear of the scene to above the push's start, a
//! straight descent, the push at the trained speed, a straight lift, and a transit back to
//! the home configuration, where the camera sees the table for the next estimate.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Translation3, Vector3};
use orl_motion::{
    CartesianOptions, CollisionOptions, CollisionWorld, LineFrame, RrtOptions, cartesian_line,
    rrt_connect,
};
use orl_robot_model::{IkOptions, JointVector, Panda};
use orl_scenario::{Object, SceneInstance, Table};
use orl_skills::{EdgePushMotion, MotionSpec, SkillError};

use crate::sampled::{ActionSimulator, split_sample};
use crate::skill_actions::{PlanningSkill, yaw_of};
use crate::streams::{SceneGeometry, StreamSettings};

/// Why no step could be made.
#[derive(Debug, thiserror::Error)]
pub enum SkillStepError {
    #[error("skill `{0}`: its bundle has no [motion] table, so the arm cannot carry it out")]
    NoMotion(String),
    #[error(
        "skill `{0}`: its policy reads an observation the planner does not build from the \
         scene estimate (only the top-down view of planning.observation)"
    )]
    NoObservation(String),
    #[error("no object `{0}` in the scene as perception sees it")]
    UnknownObject(String),
    #[error("`{0}` stands on no table")]
    NotOnATable(String),
    #[error(
        "skill `{skill}`: {steps} steps taken, the most its bundle allows, and its effect is not reached"
    )]
    OutOfSteps { skill: String, steps: u32 },
    #[error("skill `{skill}` expects {expected} object(s), the call names {given}")]
    Arguments {
        skill: String,
        expected: usize,
        given: usize,
    },
    #[error("the policy: {0}")]
    Policy(#[source] SkillError),
    #[error("push from ({:.3}, {:.3}) to ({:.3}, {:.3}): {reason}", start[0], start[1], end[0], end[1])]
    Unreachable {
        start: [f64; 2],
        end: [f64; 2],
        reason: String,
    },
    #[error("collision scene: {0}")]
    World(#[from] orl_motion::WorldError),
    #[error(
        "skill `{skill}`: a planned push is its line, 4 numbers (from x, y, to x, y); the call \
         carries {given}"
    )]
    PlannedLine { skill: String, given: usize },
    #[error(
        "skill `{skill}`: a sampled action is {expected} numbers (the goal's, if steered, then \
         the action's); the call carries {given}"
    )]
    SampledAction {
        skill: String,
        expected: usize,
        given: usize,
    },
}

/// One motion of a step, as the executive runs it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepMotion {
    pub name: &'static str,
    pub path: Vec<JointVector>,
    /// What the fingers do once the path is done.
    pub fingers: Option<Fingers>,
    /// Shortest duration, s (0: the executive's limits decide).
    pub min_duration_s: f64,
}

/// What the fingers do at the end of a step's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fingers {
    /// Move to this opening, m total (closing without holding, or letting go).
    Move(f64),
    /// Close on an object expected `width` wide: a grasp the executive verifies.
    Grasp { width: f64 },
}

/// What one step found.
#[derive(Debug, Clone, PartialEq)]
pub enum SkillStep {
    /// The next action can be taken: the skill's effect is reached.
    Done,
    /// The motions of π's next action.
    Motion {
        action: Vec<f32>,
        /// What the action does in the table plane, world frame: the pusher's line
        /// (EdgePush), or the bar's grip from where it is set down to where the turn ends
        /// (the grip stays put: the sweep's set-down and turned bar centres).
        push: ([f64; 2], [f64; 2]),
        motions: Vec<StepMotion>,
    },
}

/// Levels of each action element the nearest feasible action is looked for among, as
/// shares of its range (with the policy's own value).
const ACTION_LEVELS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// Actions of the box `low`..`high` near `action`, nearest first (distance in shares of each
/// element's range): every combination of [`ACTION_LEVELS`] and `action`'s own values, each
/// once, but `action` itself.
fn nearest_actions(action: &[f32], low: &[f64], high: &[f64]) -> Vec<Vec<f32>> {
    let levels: Vec<Vec<f64>> = action
        .iter()
        .zip(low.iter().zip(high))
        .map(|(&a, (&lo, &hi))| {
            let mut v: Vec<f64> = ACTION_LEVELS.iter().map(|t| lo + t * (hi - lo)).collect();
            v.push(f64::from(a).clamp(lo, hi));
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        })
        .collect();
    let mut all: Vec<(f64, Vec<f32>)> = vec![(0.0, Vec::new())];
    for (k, values) in levels.iter().enumerate() {
        let range = (high[k] - low[k]).max(f64::EPSILON);
        all = all
            .into_iter()
            .flat_map(|(d, prefix)| {
                values.iter().map(move |&v| {
                    let share = (v - f64::from(action[k])) / range;
                    let mut next = prefix.clone();
                    next.push(v as f32);
                    (d + share * share, next)
                })
            })
            .collect();
    }
    all.retain(|(d, _)| *d > 0.0);
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    all.into_iter().map(|(_, a)| a).collect()
}

/// Extension rounds of a transit's RRT-Connect search.
const TRANSIT_ITERATIONS: usize = 5_000;
/// IK solutions above the push's start a step chooses from.
const IK_SOLUTIONS: usize = 8;

/// Sweeps the arm can make that a refused one's replacement is chosen among by their
/// simulated effect: the nearest this many to π's action.
const FALLBACK_CHOICES: usize = 6;

/// The next step of `skill` on `objects` (the call's order) towards `goal`, in `scene` (the
/// believed one), with the arm at `start`; `home` is where the step ends. `step` counts the
/// steps taken before in this call. `effects`, where given, is the model a sweep the arm
/// cannot make is replaced by its effect with (else by the nearest the arm can make).
#[allow(clippy::too_many_arguments)]
pub fn plan_skill_step(
    scene: &SceneInstance,
    panda: &Panda,
    skill: &PlanningSkill,
    objects: &[String],
    goal: &[f64],
    start: &JointVector,
    home: &JointVector,
    step: u32,
    seed: u64,
    effects: Option<&dyn ActionSimulator>,
) -> Result<SkillStep, SkillStepError> {
    let spec = motion_of_call(skill, objects)?;
    let max_steps = match spec {
        MotionSpec::EdgePush(m) => m.max_steps,
        MotionSpec::Sweep(m) => m.max_steps,
    };
    let target = &objects[skill.spec.target_index];
    let (object, table) = seen_on_its_table(scene, target)?;

    // The effect: what η judged in planning, now on the object where it is seen, among
    // every other object where it is seen but the skill's own tool. A sweep ends with the
    // bar against the cup it carried; the plan that follows moves the bar where it blocks
    // the pick, while another sweep would only carry the cup about with the bar beside it.
    let geometry = SceneGeometry::new(scene, panda.clone(), StreamSettings::default())?;
    let others: Vec<(String, Isometry3<f64>)> = scene
        .objects
        .iter()
        .filter(|o| &o.name != target && !objects.contains(&o.name))
        .map(|o| (o.name.clone(), o.pose))
        .collect();
    if geometry.pick_possible(target, &object.pose, &others) {
        let at = object.pose.translation.vector;
        tracing::info!(
            "{}: `{target}` can be picked where it is seen, ({:.3}, {:.3}, {:.3})",
            skill.name(),
            at.x,
            at.y,
            at.z
        );
        return Ok(SkillStep::Done);
    }
    if step >= max_steps {
        return Err(SkillStepError::OutOfSteps {
            skill: skill.name().to_string(),
            steps: step,
        });
    }
    let motion = match spec {
        MotionSpec::EdgePush(m) => m,
        MotionSpec::Sweep(m) => {
            let action = skill.act_in(scene, objects, goal)?;
            let tool = &objects[1 - skill.spec.target_index];
            let sweep = |a: Vec<f32>| {
                crate::sweep_step::plan_sweep(
                    scene, panda, m, tool, target, goal, a, start, home, seed,
                )
            };
            let refused = match sweep(action.clone()) {
                Err(e @ SkillStepError::Unreachable { .. }) => e,
                done => return done,
            };
            // π never saw what stands beside the table (the high table the hand would meet
            // setting the bar down by it, a second cup where the bar would be set down):
            // among the nearest actions the arm can carry out here, the first whose effect
            // lets the cup be picked, as the effect model has it.
            let space = &skill.manifest.spaces.action;
            let mut feasible = Vec::new();
            for candidate in nearest_actions(&action, space.low(), space.high()) {
                if let Ok(step) = sweep(candidate.clone()) {
                    feasible.push((candidate, step));
                    if effects.is_none() || feasible.len() == FALLBACK_CHOICES {
                        break;
                    }
                }
            }
            let (chosen, why) = match effects {
                Some(model) if feasible.len() > 1 => {
                    let end = [0, 1].map(|k| goal.get(k).copied().unwrap_or(f64::NAN));
                    choose_by_effect(&feasible, end, |a| {
                        let poses = model.simulate(skill, scene, objects, Some(end), a)?;
                        let pose = poses[skill.spec.target_index];
                        Ok((geometry.pick_possible(target, &pose, &others), pose))
                    })
                }
                _ => (0, "the nearest that can".to_string()),
            };
            let Some((candidate, step)) = feasible.into_iter().nth(chosen) else {
                return Err(refused);
            };
            tracing::info!(
                "π's sweep {action:?} cannot be carried out ({refused}); {why}: {candidate:?}"
            );
            return Ok(step);
        }
    };

    let action = skill.act_in(scene, objects, goal)?;
    action_push(
        scene, panda, motion, object, table, action, start, home, seed,
    )
}

/// Which of `feasible` (nearest to π's action first) to carry out, and why: the first whose
/// effect (`effect` of its action: whether the target can then be picked, and its pose) lets
/// the target be picked; else the one that leaves it nearest `goal` among those whose effect
/// the model gives at all (the cup stayed on its table, the hand could follow); else the
/// nearest.
fn choose_by_effect<S>(
    feasible: &[(Vec<f32>, S)],
    goal: [f64; 2],
    mut effect: impl FnMut(&[f32]) -> Result<(bool, Isometry3<f64>), String>,
) -> (usize, String) {
    let mut kept: Option<(f64, usize)> = None;
    for (i, (action, _)) in feasible.iter().enumerate() {
        match effect(action) {
            Ok((true, pose)) => {
                let at = pose.translation.vector;
                return (
                    i,
                    format!(
                        "the nearest of {} that can whose simulated effect leaves the cup \
                         where it can be picked, ({:.3}, {:.3})",
                        feasible.len(),
                        at.x,
                        at.y
                    ),
                );
            }
            Ok((false, pose)) => {
                let d = (pose.translation.vector.xy() - nalgebra::Vector2::from(goal)).norm();
                if kept.is_none_or(|(best, _)| d < best) {
                    kept = Some((d, i));
                }
            }
            Err(e) => tracing::debug!(?action, "simulated sweep: {e}"),
        }
    }
    match kept {
        Some((d, i)) => (
            i,
            format!(
                "none of the {} nearest that can is simulated to leave the cup where it can be \
                 picked; the one that leaves it nearest its goal ({d:.3} m)",
                feasible.len()
            ),
        ),
        None => (
            0,
            format!(
                "every one of the {} nearest that can loses the cup in simulation; the nearest",
                feasible.len()
            ),
        ),
    }
}

/// The step of the push `action` asks for on `object` (standing on `table`, as it is seen),
/// from `start` back to `home`.
#[allow(clippy::too_many_arguments)]
fn action_push(
    scene: &SceneInstance,
    panda: &Panda,
    motion: &EdgePushMotion,
    object: &Object,
    table: &Table,
    action: Vec<f32>,
    start: &JointVector,
    home: &JointVector,
    seed: u64,
) -> Result<SkillStep, SkillStepError> {
    let centre = object.pose.translation.vector;
    let (from, to) = motion.push_line(
        &action,
        [centre.x, centre.y],
        object.shape.footprint_radius(),
    );
    let motions = push_motions(
        scene,
        panda,
        motion,
        &object.name,
        table.top_z(),
        from,
        to,
        start,
        home,
        seed,
    )?;
    Ok(SkillStep::Motion {
        action,
        push: (from, to),
        motions,
    })
}

/// The motion `skill` is carried out with, for a call on `objects`: refused where its bundle
/// has no `[motion]` table or the call names the wrong number of objects.
fn motion_of_call<'a>(
    skill: &'a PlanningSkill,
    objects: &[String],
) -> Result<&'a MotionSpec, SkillStepError> {
    let Some(spec) = &skill.manifest.motion else {
        return Err(SkillStepError::NoMotion(skill.name().to_string()));
    };
    if objects.len() != skill.spec.objects {
        return Err(SkillStepError::Arguments {
            skill: skill.name().to_string(),
            expected: skill.spec.objects,
            given: objects.len(),
        });
    }
    Ok(spec)
}

/// The object `target` as perception sees it in `scene`, and the table it stands on.
fn seen_on_its_table<'a>(
    scene: &'a SceneInstance,
    target: &str,
) -> Result<(&'a Object, &'a Table), SkillStepError> {
    let object = scene
        .object(target)
        .ok_or_else(|| SkillStepError::UnknownObject(target.to_string()))?;
    let table = scene
        .table(&object.support)
        .ok_or_else(|| SkillStepError::NotOnATable(target.to_string()))?;
    Ok((object, table))
}

/// HB's step of a push it planned (the skill call's `line`, `[from x, from y, to x, to y]`
/// of the pusher's centre, world frame): the push carried out once, where it was planned,
/// then taken as done without a look (HB assumes its effects). The same motions as a
/// learned push's: only where the line comes from differs.
#[allow(clippy::too_many_arguments)]
pub fn plan_planned_push(
    scene: &SceneInstance,
    panda: &Panda,
    skill: &PlanningSkill,
    objects: &[String],
    line: &[f64],
    start: &JointVector,
    home: &JointVector,
    step: u32,
    seed: u64,
) -> Result<SkillStep, SkillStepError> {
    let MotionSpec::EdgePush(motion) = motion_of_call(skill, objects)? else {
        return Err(SkillStepError::NoMotion(skill.name().to_string()));
    };
    let &[fx, fy, tx, ty] = line else {
        return Err(SkillStepError::PlannedLine {
            skill: skill.name().to_string(),
            given: line.len(),
        });
    };
    if step > 0 {
        return Ok(SkillStep::Done);
    }
    let target = &objects[skill.spec.target_index];
    let (_, table) = seen_on_its_table(scene, target)?;
    let (from, to) = ([fx, fy], [tx, ty]);
    let motions = push_motions(
        scene,
        panda,
        motion,
        target,
        table.top_z(),
        from,
        to,
        start,
        home,
        seed,
    )?;
    Ok(SkillStep::Motion {
        action: Vec::new(),
        push: (from, to),
        motions,
    })
}

/// SB's step of an action it sampled (the skill call's `x_g`: the goal, for a steered skill,
/// then the action): the action carried out once from what is seen, as π's action would be,
/// then taken as done without a look (SB takes the simulated effect as certain).
#[allow(clippy::too_many_arguments)]
pub fn plan_sampled_action(
    scene: &SceneInstance,
    panda: &Panda,
    skill: &PlanningSkill,
    objects: &[String],
    x_g: &[f64],
    start: &JointVector,
    home: &JointVector,
    step: u32,
    seed: u64,
) -> Result<SkillStep, SkillStepError> {
    let spec = motion_of_call(skill, objects)?;
    let (goal, action) = split_sample(skill, x_g);
    let goal_len = if skill.spec.steered { 2 } else { 0 };
    let expected = goal_len + skill.manifest.spaces.action.low().len();
    if x_g.len() != expected {
        return Err(SkillStepError::SampledAction {
            skill: skill.name().to_string(),
            expected,
            given: x_g.len(),
        });
    }
    if step > 0 {
        return Ok(SkillStep::Done);
    }
    let action: Vec<f32> = action.iter().map(|&a| a as f32).collect();
    let target = &objects[skill.spec.target_index];
    let (object, table) = seen_on_its_table(scene, target)?;
    match spec {
        MotionSpec::Sweep(m) => {
            let tool = &objects[1 - skill.spec.target_index];
            let goal = goal.map(Vec::from).unwrap_or_default();
            crate::sweep_step::plan_sweep(
                scene, panda, m, tool, target, &goal, action, start, home, seed,
            )
        }
        MotionSpec::EdgePush(m) => {
            action_push(scene, panda, m, object, table, action, start, home, seed)
        }
    }
}

/// The motions of one push of the pusher's centre from `from` to `to` (world frame, in the
/// plane of a table top at height `top_z`) on the object `target` of `scene`, from `start`
/// back to `home`: the motion the training environment's arm mode makes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn push_motions(
    scene: &SceneInstance,
    panda: &Panda,
    motion: &EdgePushMotion,
    target: &str,
    top_z: f64,
    from: [f64; 2],
    to: [f64; 2],
    start: &JointVector,
    home: &JointVector,
    seed: u64,
) -> Result<Vec<StepMotion>, SkillStepError> {
    let unreachable = |reason: String| SkillStepError::Unreachable {
        start: from,
        end: to,
        reason,
    };
    let z = top_z + motion.tcp_height();
    let home_yaw = yaw_of(&(scene.robot.base * panda.tcp_pose(home)));
    let nearest = EdgePushMotion::hand_yaw((to[1] - from[1]).atan2(to[0] - from[0]), home_yaw);
    let line = Vector3::new(to[0] - from[0], to[1] - from[1], 0.0);

    // Transits keep clear of the tables and of every object where it is seen, fingers closed.
    let world = CollisionWorld::from_scene(
        scene,
        panda,
        &CollisionOptions {
            finger: Some(0.0),
            ..CollisionOptions::default()
        },
    )?;
    // The contact motions are the skill's own: kinematics only, as the arm mode trains them.
    let contact = CartesianOptions {
        check_collisions: false,
        ..CartesianOptions::default()
    };
    let base = scene.robot.base;
    // The closed fingers are square: each quarter turn of the hand presents the same face to
    // the push. The one nearest the wrist's yaw at home first (as training turns it), the
    // others where that one's hand or arm would meet the scene (a higher table beside).
    let mut first_failure = None;
    let mut tried = 0;
    let candidates = [0.0, FRAC_PI_2, -FRAC_PI_2, PI]
        .into_iter()
        .flat_map(|turn| {
            let first = Isometry3::from_parts(
                Translation3::new(from[0], from[1], z),
                orl_grasps::top_down(nearest + turn),
            );
            let above = Translation3::new(0.0, 0.0, EdgePushMotion::APPROACH) * first;
            panda
                .inverse_kinematics(
                    &(base.inverse() * above),
                    &IkOptions::analytic_near(*start, IK_SOLUTIONS),
                )
                .unwrap_or_default()
        });
    for solution in candidates
        .inspect(|_| tried += 1)
        .filter(|q| world.is_valid(q))
    {
        let q = &solution;
        let lines = (|| {
            let descent = cartesian_line(
                &world,
                q,
                &Vector3::new(0.0, 0.0, -EdgePushMotion::APPROACH),
                LineFrame::World,
                &contact,
            )?;
            let at = *descent.end().unwrap_or(q);
            let push = cartesian_line(&world, &at, &line, LineFrame::World, &contact)?;
            let at = *push.end().unwrap_or(&at);
            let lift = cartesian_line(
                &world,
                &at,
                &Vector3::new(0.0, 0.0, EdgePushMotion::RETREAT),
                LineFrame::World,
                &contact,
            )?;
            Ok::<_, orl_motion::CartesianError>((descent, push, lift))
        })();
        let (descent, push, lift) = match lines {
            Ok(l) => l,
            Err(e) => {
                first_failure.get_or_insert_with(|| format!("line: {e}"));
                continue;
            }
        };
        let options = RrtOptions {
            seed,
            max_iterations: TRANSIT_ITERATIONS,
            ..RrtOptions::default()
        };
        let to_push = match rrt_connect(&world, start, q, &options) {
            Ok(p) => p,
            Err(e) => {
                first_failure.get_or_insert_with(|| format!("transit to the push: {e}"));
                continue;
            }
        };
        // The object has moved: the way home leaves it out (the lift took the hand clear).
        let mut after = world.clone();
        after.remove_obstacle(target)?;
        let lifted = *lift.end().unwrap_or(q);
        let to_home = match rrt_connect(&after, &lifted, home, &options) {
            Ok(p) => p,
            Err(e) => {
                first_failure.get_or_insert_with(|| format!("transit home: {e}"));
                continue;
            }
        };
        let timed = |length: f64| length / motion.speed + motion.ramp;
        let motions = vec![
            StepMotion {
                name: "close_hand",
                path: vec![*start],
                fingers: Some(Fingers::Move(0.0)),
                min_duration_s: 0.0,
            },
            StepMotion {
                name: "skill_transit",
                path: to_push.waypoints,
                fingers: None,
                min_duration_s: 0.0,
            },
            StepMotion {
                name: "skill_descent",
                path: descent.waypoints,
                fingers: None,
                min_duration_s: timed(EdgePushMotion::APPROACH),
            },
            StepMotion {
                name: "skill_push",
                path: push.waypoints,
                fingers: None,
                min_duration_s: timed(line.norm()),
            },
            StepMotion {
                name: "skill_lift",
                path: lift.waypoints,
                fingers: None,
                min_duration_s: timed(EdgePushMotion::RETREAT),
            },
            StepMotion {
                name: "skill_home",
                path: to_home.waypoints,
                fingers: None,
                min_duration_s: 0.0,
            },
        ];
        return Ok(motions);
    }
    Err(unreachable(first_failure.unwrap_or_else(|| {
        format!(
            "none of the {tried} IK solutions above its start (four turns of the hand) is \
             clear of the scene"
        )
    })))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A refused sweep's replacement: the first the effect model lets the cup be picked
    /// after; else the one it leaves nearest the goal; else the nearest to π's.
    #[test]
    fn a_replacement_sweep_is_chosen_by_its_simulated_effect() {
        let feasible: Vec<(Vec<f32>, ())> = (0..4).map(|i| (vec![i as f32], ())).collect();
        let at = |x: f64| Isometry3::translation(x, 0.0, 0.7);
        let goal = [0.5, 0.0];
        // Lost, kept 0.4 m from the goal, kept 0.1 m from it, pickable (else 0.3 m from it).
        let effect = |pickable: bool| {
            move |a: &[f32]| match a[0] as usize {
                0 => Err("off the table".to_string()),
                1 => Ok((false, at(0.9))),
                2 => Ok((false, at(0.6))),
                _ => Ok((pickable, at(if pickable { 0.55 } else { 0.8 }))),
            }
        };
        assert_eq!(choose_by_effect(&feasible, goal, effect(true)).0, 3);
        let (i, why) = choose_by_effect(&feasible, goal, effect(false));
        assert_eq!(i, 2, "{why}");
        assert!(why.contains("(0.100 m)"), "{why}");
        let lost = choose_by_effect(&feasible, goal, |_| Err("off the table".to_string()));
        assert_eq!(lost.0, 0, "{}", lost.1);
    }

    #[test]
    fn nearer_actions_come_first_each_once_within_the_box() {
        let (low, high) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0]);
        let action = [0.94f32, -0.83, 3.0];
        let near = nearest_actions(&action, &low, &high);
        // Five levels and the element's own value each; the third, clamped into the box, is
        // its top level. The action itself is outside the box, so none is left out.
        assert_eq!(near.len(), 6 * 6 * 5);
        let distance = |a: &[f32]| -> f64 {
            (0..3)
                .map(|k| ((f64::from(a[k]) - f64::from(action[k])) / (high[k] - low[k])).powi(2))
                .sum()
        };
        for w in near.windows(2) {
            assert!(distance(&w[0]) <= distance(&w[1]) + 1e-12);
        }
        for a in &near {
            for k in 0..3 {
                assert!((low[k]..=high[k]).contains(&f64::from(a[k])), "{a:?}");
            }
        }
        let mut unique = near.clone();
        unique.sort_by(|a, b| a.partial_cmp(b).unwrap());
        unique.dedup();
        assert_eq!(unique.len(), near.len());
        // The nearest is the action brought into the box, then a0 moved to its nearest level.
        assert_eq!(near[0], vec![0.94, -0.83, 2.0]);
        assert_eq!(near[1], vec![1.0, -0.83, 2.0]);
    }
}
