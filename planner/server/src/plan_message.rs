//! A `orl_domain::plan::Plan` written into the fixed-size `orl_messages::Plan` the executive runs.
//!
//! The message runs each action's joint path and then issues its hand command. A plan step with
//! an approach (pick, place) moves in, acts with the hand and moves back out, so it becomes two
//! planned actions: `pick` (the approach path, then the grasp) and `pick_retreat` (the same path
//! reversed, hand held). Every other step is one action whose hand command is `Hold`.

use orl_domain::plan::{HandAction, Motion, Plan, PlanStep};
use orl_domain::skill_step::{Fingers, SkillStep};
use orl_messages::plan::{PlanBuildError, SkillCall, Symbol};
use orl_messages::{GripperAction, GripperCommand, JOINTS, PlanOutcome};

/// Suffix of the action that follows an approach step back out.
pub const RETREAT_SUFFIX: &str = "_retreat";
/// Name of the action that only opens the hand, where a plan starts with an approach.
pub const OPEN_ACTION: &str = "open_hand";

/// Closing speed of a grasp, m/s: half the hand's 0.2 m/s, so contact is gentle.
pub const GRASP_SPEED: f64 = 0.1;
/// Grasp force, N: the Franka Hand's continuous force.
pub const GRASP_FORCE: f64 = 20.0;
/// Opening speed of a release, m/s: the hand's maximum.
pub const RELEASE_SPEED: f64 = 0.2;

/// Why a plan does not fit the message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanMessageError {
    #[error("plan step {step} ({action}): {source}")]
    Capacity {
        step: usize,
        action: String,
        source: PlanBuildError,
    },
    #[error(
        "plan step {step} ({action}): an {what} step before any skill: nothing made it \
         uncertain, so the plan is refused before any motion"
    )]
    NotCarried {
        step: usize,
        action: String,
        what: &'static str,
    },
    #[error("plan step {step} ({action}): waypoint {waypoint} is not finite: {q:?}")]
    NotFinite {
        step: usize,
        action: String,
        waypoint: usize,
        q: [f64; JOINTS],
    },
}

/// The hand command that ends an approach (libfranka's convention: a grasp names the expected
/// object width; the executive adds its tolerances).
pub fn gripper_command(hand: &HandAction) -> GripperCommand {
    match *hand {
        HandAction::Grasp { width } => GripperCommand {
            action: GripperAction::Grasp,
            width,
            speed: GRASP_SPEED,
            force: GRASP_FORCE,
        },
        HandAction::Release { width } => GripperCommand {
            action: GripperAction::Move,
            width,
            speed: RELEASE_SPEED,
            force: 0.0,
        },
    }
}

/// A symbol's text cut to its capacity at a character boundary, ending in "..." when cut:
/// arguments such as a configuration print longer than a `Symbol` holds, and they are labels
/// for people (the paths carry the geometry).
fn fit_symbol(text: &str) -> String {
    if text.len() <= Symbol::CAPACITY {
        return text.to_owned();
    }
    let mut end = Symbol::CAPACITY - 3;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}...", &text[..end])
}

/// The planned actions of one step: (name, args, path, hand command).
type Action = (String, Vec<String>, Vec<[f64; JOINTS]>, GripperCommand);

fn step_actions(step: &PlanStep) -> Vec<Action> {
    let args: Vec<String> = step.args.iter().map(|a| fit_symbol(a)).collect();
    let hold = GripperCommand::default();
    match &step.motion {
        Motion::Path { path } => vec![(step.action.clone(), args, path.clone(), hold)],
        // Cut off by write_plan before it gets here.
        Motion::Skill(_) | Motion::Observe => Vec::new(),
        Motion::Approach { path, hand } => {
            let back: Vec<[f64; JOINTS]> = path.iter().rev().copied().collect();
            let retreat_args = step.object.iter().cloned().collect();
            vec![
                (
                    step.action.clone(),
                    args,
                    path.clone(),
                    gripper_command(hand),
                ),
                (
                    format!("{}{RETREAT_SUFFIX}", step.action),
                    retreat_args,
                    back,
                    hold,
                ),
            ]
        }
    }
}

/// Writes `plan` into `out` in place (a loaned shared-memory sample or a boxed message):
/// every action with its path in the waypoint pool and its hand command, outcome `Solved`.
/// On error `out` is left cleared (no actions, outcome `Empty`), never half written.
/// Sequences, times and the planning time are the caller's.
pub fn write_plan(plan: &Plan, out: &mut orl_messages::Plan) -> Result<(), PlanMessageError> {
    out.clear();
    // The executive runs the plan up to its first skill; the skill's steps come from their
    // own requests, and what follows is grounded again from what is seen after it.
    let skill = plan
        .steps
        .iter()
        .position(|s| matches!(s.motion, Motion::Skill(_)));
    let before = &plan.steps[..skill.unwrap_or(plan.steps.len())];
    if let Some((i, step)) = before
        .iter()
        .enumerate()
        .find(|(_, s)| matches!(s.motion, Motion::Observe))
    {
        return Err(PlanMessageError::NotCarried {
            step: i,
            action: step.action.clone(),
            what: "observe",
        });
    }
    if let Some(i) = skill
        && let Motion::Skill(call) = &plan.steps[i].motion
    {
        let objects: Vec<&str> = call.objects.iter().map(String::as_str).collect();
        out.skill = SkillCall::new(&call.skill, &objects, &call.sub_goal).map_err(|source| {
            PlanMessageError::Capacity {
                step: i,
                action: plan.steps[i].action.clone(),
                source,
            }
        })?;
        out.skill.optimism = call.optimism;
    }
    let mut actions: Vec<(usize, Action)> = before
        .iter()
        .enumerate()
        .flat_map(|(i, step)| step_actions(step).into_iter().map(move |a| (i, a)))
        .collect();
    open_before_grasps(&mut actions);
    let result = actions
        .into_iter()
        .try_for_each(|(i, (name, args, path, gripper))| {
            let step = &plan.steps[i];
            if let Some((w, q)) = path
                .iter()
                .enumerate()
                .find(|(_, q)| q.iter().any(|v| !v.is_finite()))
            {
                return Err(PlanMessageError::NotFinite {
                    step: i,
                    action: step.action.clone(),
                    waypoint: w,
                    q: *q,
                });
            }
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            out.push_action(&name, &args, &path, gripper)
                .map(|_| ())
                .map_err(|source| PlanMessageError::Capacity {
                    step: i,
                    action: step.action.clone(),
                    source,
                })
        });
    match result {
        Ok(()) => {
            out.outcome = PlanOutcome::Solved;
            Ok(())
        }
        Err(e) => {
            out.clear();
            Err(e)
        }
    }
}

/// Finger speed of a skill's hand motions, m/s: as the training environment's arm mode.
pub const SKILL_FINGER_SPEED: f64 = 0.1;

/// Writes one skill step into `out`: its motions (outcome `Solved`), or nothing to run
/// (outcome `Done`) once the skill's effect is reached. `call` is the request's, echoed.
pub fn write_step(
    step: &SkillStep,
    call: &SkillCall,
    out: &mut orl_messages::Plan,
) -> Result<(), PlanMessageError> {
    out.clear();
    let SkillStep::Motion { motions, .. } = step else {
        out.outcome = PlanOutcome::Done;
        out.skill = *call;
        return Ok(());
    };
    let args: Vec<&str> = call.objects().collect();
    for (i, m) in motions.iter().enumerate() {
        if let Some((w, q)) = m
            .path
            .iter()
            .enumerate()
            .find(|(_, q)| q.iter().any(|v| !v.is_finite()))
        {
            out.clear();
            return Err(PlanMessageError::NotFinite {
                step: i,
                action: m.name.to_string(),
                waypoint: w,
                q: *q,
            });
        }
        let gripper = match m.fingers {
            None => GripperCommand::default(),
            Some(Fingers::Move(width)) => GripperCommand {
                action: GripperAction::Move,
                width,
                speed: SKILL_FINGER_SPEED,
                force: 0.0,
            },
            Some(Fingers::Grasp { width }) => gripper_command(&HandAction::Grasp { width }),
        };
        match out.push_action(m.name, &args, &m.path, gripper) {
            Ok(index) => out.set_min_duration(index, m.min_duration_s),
            Err(source) => {
                out.clear();
                return Err(PlanMessageError::Capacity {
                    step: i,
                    action: m.name.to_string(),
                    source,
                });
            }
        }
    }
    out.outcome = PlanOutcome::Solved;
    out.skill = *call;
    Ok(())
}

/// The hand's full opening, m: what the planner's collision model gives the fingers in every
/// motion (`finger_max` a side), and what a release opens to.
const HAND_OPEN: f64 = 0.08;

/// Opens the hand fully at the end of the action before each grasp's approach (at its
/// pre-grasp), so the fingers come down around the object as planned: a run starts with the
/// fingers at the scenario's width (0.04 m, a cup's exact width), and nothing else opens them
/// before the first pick. A plan that starts with an approach gets a one-waypoint action that
/// opens the hand where the approach begins.
fn open_before_grasps(actions: &mut Vec<(usize, Action)>) {
    let open = gripper_command(&HandAction::Release { width: HAND_OPEN });
    let mut i = 0;
    while i < actions.len() {
        if actions[i].1.3.action == GripperAction::Grasp {
            match i.checked_sub(1) {
                Some(before) if actions[before].1.3.action == GripperAction::Hold => {
                    actions[before].1.3 = open;
                }
                Some(_) => {}
                None => {
                    let (step, (_, _, path, _)) = &actions[i];
                    let at = path.first().copied().into_iter().collect();
                    actions.insert(i, (*step, (OPEN_ACTION.to_string(), Vec::new(), at, open)));
                    i += 1;
                }
            }
        }
        i += 1;
    }
}

/// `plan` as a heap-allocated message, built in place (it is about 1 MB).
pub fn plan_message(plan: &Plan) -> Result<Box<orl_messages::Plan>, PlanMessageError> {
    let mut out = orl_messages::boxed_default::<orl_messages::Plan>();
    write_plan(plan, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_domain::solve::{PlanningOptions, plan_scene};
    use orl_messages::plan::{PLAN_MAX_ACTIONS, PLAN_MAX_WAYPOINTS};
    use orl_robot_model::Panda;
    use orl_scenario::Scenario;

    fn pick_place_plan() -> Plan {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/pick-place.toml"
        );
        let scene = Scenario::load(path).unwrap().instantiate(3).unwrap();
        let options = PlanningOptions {
            seed: 3,
            ..PlanningOptions::default()
        };
        plan_scene(&scene, &Panda::new(), &options).unwrap()
    }

    #[test]
    fn a_pick_place_plan_round_trips_with_its_waypoints_and_hand_commands() {
        let plan = pick_place_plan();
        let msg = plan_message(&plan).unwrap();
        assert_eq!(msg.outcome, PlanOutcome::Solved);
        // Every step's paths in order, approaches followed by their retreat.
        let mut index = 0;
        for step in &plan.steps {
            let paths = step.motion.paths();
            for (k, path) in paths.iter().enumerate() {
                let action = &msg.actions()[index];
                let expected_name = if k == 0 {
                    step.action.clone()
                } else {
                    format!("{}{RETREAT_SUFFIX}", step.action)
                };
                assert_eq!(action.name.as_str(), expected_name);
                assert_eq!(msg.path(index), path.as_slice(), "action {index}");
                // The action before a grasp's approach ends opening the hand fully.
                let before_grasp = msg
                    .actions()
                    .get(index + 1)
                    .is_some_and(|a| a.gripper.action == GripperAction::Grasp);
                let expected_hand = match (&step.motion, k) {
                    (Motion::Approach { hand, .. }, 0) => gripper_command(hand),
                    _ if before_grasp => gripper_command(&HandAction::Release { width: 0.08 }),
                    _ => GripperCommand::default(),
                };
                assert_eq!(action.gripper, expected_hand, "action {index}");
                index += 1;
            }
        }
        assert_eq!(msg.actions().len(), index);
        assert_eq!(msg.waypoints().len(), plan.waypoint_count());
        let names: Vec<&str> = msg.actions().iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "move_free",
                "pick",
                "pick_retreat",
                "move_holding",
                "place",
                "place_retreat"
            ]
        );
        // The grasp names the object's width; the release opens the hand fully.
        let grasp = msg.actions()[1].gripper;
        assert_eq!(grasp.action, GripperAction::Grasp);
        assert!((0.03..=0.07).contains(&grasp.width), "{grasp:?}");
        let release = msg.actions()[4].gripper;
        assert_eq!(release.action, GripperAction::Move);
        assert_eq!(release.width, 0.08);
        // Object names survive; a configuration's long label is cut to fit.
        assert_eq!(msg.actions()[1].args().next(), Some("cup"));
        assert_eq!(msg.actions()[2].args().collect::<Vec<_>>(), ["cup"]);
        assert!(msg.actions()[0].args().all(|a| a.len() <= Symbol::CAPACITY));
    }

    #[test]
    fn the_hand_opens_fully_before_every_grasp_even_where_the_plan_starts_with_one() {
        let mut plan = pick_place_plan();
        let msg = plan_message(&plan).unwrap();
        let open = gripper_command(&HandAction::Release { width: 0.08 });
        assert_eq!(msg.actions()[0].name.as_str(), "move_free");
        assert_eq!(msg.actions()[0].gripper, open);
        // Without the motion to the pre-grasp, an action of one waypoint opens it there.
        plan.steps.remove(0);
        let msg = plan_message(&plan).unwrap();
        let first = &msg.actions()[0];
        assert_eq!(first.name.as_str(), OPEN_ACTION);
        assert_eq!(first.gripper, open);
        assert_eq!(msg.path(0).len(), 1);
        assert_eq!(msg.path(0)[0], msg.path(1)[0]);
        assert_eq!(msg.actions()[1].gripper.action, GripperAction::Grasp);
    }

    #[test]
    fn a_plan_beyond_the_capacities_is_refused_and_leaves_the_message_cleared() {
        let mut plan = pick_place_plan();
        let Motion::Path { path } = &plan.steps[0].motion else {
            panic!("move_free is a path")
        };
        let q = path[0];
        let mut short = plan.steps[0].clone();
        short.motion = Motion::Path { path: vec![q] };
        // One step with more waypoints than the pool holds.
        plan.steps[0].motion = Motion::Path {
            path: vec![q; PLAN_MAX_WAYPOINTS + 1],
        };
        let mut msg = orl_messages::boxed_default::<orl_messages::Plan>();
        let err = write_plan(&plan, &mut msg).unwrap_err();
        assert!(
            err.to_string().contains("plan step 0 (move_free)")
                && err.to_string().contains("Plan.waypoints"),
            "{err}"
        );
        assert!(msg.actions().is_empty());
        assert_eq!(msg.outcome, PlanOutcome::Empty);
        // More actions than the message holds.
        plan.steps = vec![short; PLAN_MAX_ACTIONS + 1];
        let err = plan_message(&plan).unwrap_err();
        assert!(err.to_string().contains("Plan.actions"), "{err}");
    }

    #[test]
    fn a_non_finite_waypoint_is_refused_by_step_and_index() {
        let mut plan = pick_place_plan();
        if let Motion::Approach { path, .. } = &mut plan.steps[1].motion {
            path[2][4] = f64::NAN;
        }
        let err = plan_message(&plan).unwrap_err();
        assert!(
            matches!(
                err,
                PlanMessageError::NotFinite {
                    step: 1,
                    waypoint: 2,
                    ..
                }
            ),
            "{err}"
        );
    }

    /// The pick-place plan with a skill and its observe put between its first two steps.
    fn plan_with_a_skill() -> Plan {
        let mut plan = pick_place_plan();
        let skill = PlanStep {
            action: "edgepush".into(),
            args: vec!["cup".into()],
            object: Some("cup".into()),
            object_pose: None,
            grasp: None,
            motion: Motion::Skill(orl_domain::plan::SkillCall {
                skill: "edgepush".into(),
                objects: vec!["cup".into()],
                initial_state: vec![0.6, 0.0, 0.0],
                sub_goal: vec![0.55, 0.22],
                expected_effect: vec![0.55, 0.23, 0.0],
                optimism: 0.7,
            }),
        };
        let observe = PlanStep {
            action: "observe".into(),
            motion: Motion::Observe,
            ..skill.clone()
        };
        plan.steps.insert(1, skill);
        plan.steps.insert(2, observe);
        plan
    }

    #[test]
    fn a_plan_is_carried_up_to_its_first_skill_which_it_names_with_its_sub_goal() {
        let plan = plan_with_a_skill();
        let msg = plan_message(&plan).unwrap();
        assert_eq!(msg.outcome, PlanOutcome::Solved);
        // Only the first step (a motion) runs; the skill's call is handed over.
        let names: Vec<&str> = msg.actions().iter().map(|a| a.name.as_str()).collect();
        assert_eq!(names, [plan.steps[0].action.as_str()]);
        assert_eq!(msg.skill.skill.as_str(), "edgepush");
        assert_eq!(msg.skill.objects().collect::<Vec<_>>(), ["cup"]);
        assert_eq!(msg.skill.goal(), &[0.55, 0.22]);
        assert_eq!(msg.skill.optimism, 0.7);
        assert!(!msg.hands_over_at_once());
        // A plan that starts with the skill has nothing to run before it.
        let mut first = plan.clone();
        first.steps.remove(0);
        let msg = plan_message(&first).unwrap();
        assert!(msg.actions().is_empty() && msg.hands_over_at_once());
        // An observe with no skill before it has nothing to observe: refused.
        let mut bare = plan;
        bare.steps.remove(1);
        let err = plan_message(&bare).unwrap_err();
        assert!(
            matches!(err, PlanMessageError::NotCarried { step: 1, .. }),
            "{err}"
        );
    }

    #[test]
    fn a_skill_step_carries_its_motions_hand_and_durations_or_says_it_is_done() {
        let call = SkillCall::new("edgepush", &["plate"], &[]).unwrap();
        let q = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        let step = SkillStep::Motion {
            action: vec![0.5, 0.5, 0.5],
            push: ([0.5, 0.0], [0.5, 0.1]),
            motions: vec![
                orl_domain::skill_step::StepMotion {
                    name: "close_hand",
                    path: vec![q],
                    fingers: Some(orl_domain::skill_step::Fingers::Move(0.0)),
                    min_duration_s: 0.0,
                },
                orl_domain::skill_step::StepMotion {
                    name: "skill_push",
                    path: vec![q, q],
                    fingers: None,
                    min_duration_s: 1.3,
                },
            ],
        };
        let mut msg = orl_messages::boxed_default::<orl_messages::Plan>();
        write_step(&step, &call, &mut msg).unwrap();
        assert_eq!(msg.outcome, PlanOutcome::Solved);
        assert_eq!(msg.skill, call);
        let a = msg.actions();
        assert_eq!(a.len(), 2);
        assert_eq!(a[0].gripper.action, GripperAction::Move);
        assert_eq!(a[0].gripper.width, 0.0);
        assert_eq!(a[1].gripper.action, GripperAction::Hold);
        assert_eq!(a[1].min_duration_s, 1.3);
        assert_eq!(a[1].args().collect::<Vec<_>>(), ["plate"]);
        write_step(&SkillStep::Done, &call, &mut msg).unwrap();
        assert_eq!(msg.outcome, PlanOutcome::Done);
        assert!(msg.actions().is_empty() && msg.hands_over_at_once());
    }

    #[test]
    fn long_labels_are_cut_at_a_character_boundary() {
        assert_eq!(fit_symbol("cup"), "cup");
        let cut = fit_symbol(&"é".repeat(40));
        assert!(cut.len() <= Symbol::CAPACITY && cut.ends_with("..."));
        assert!(Symbol::from_text(&cut).is_ok());
    }
}
