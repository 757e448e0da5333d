//! SB's grounding of a skill (the paper's sampling-based baseline, section IV): uniform
//! samples of the skill's action space (and of its goal space, for a steered skill), each
//! one's effect found by simulating it from the state the plan reaches. No Θ, no σ, no
//! policy: what a sampling-based TAMP solver knows of a skill is its action space and a
//! simulator.
//!
//! The simulation itself is not this crate's (the domain never links the physics): an
//! [`ActionSimulator`] is handed in through [`SkillSettings`](crate::skill_actions::SkillSettings),
//! and `orl-forward-sim` provides the one the planner runs, over the training
//! environments' rapier cell.

use std::fmt;
use std::hash::{Hash, Hasher};
use std::sync::Arc;

use nalgebra::Isometry3;
use orl_scenario::SceneInstance;
use orl_skills::MotionSpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::heuristic::table_under;
use crate::skill_actions::{
    PlanningSkill, RankedSubGoal, SkillState, arm_can_push, next_pick_possible, scene_in_state,
};
use crate::streams::SceneGeometry;

/// Samples simulated per call of a state's stream.
pub const SB_BATCH: usize = 8;
/// Calls of a state's stream before it is exhausted: SB_BATCH x SB_BATCHES samples a state.
pub const SB_BATCHES: usize = 16;

/// What SB asks of the simulation.
pub trait ActionSimulator: Send + Sync {
    /// The poses `objects` (the skill's, in its order) are left in by carrying `action` of
    /// `skill` out in `scene`, where the objects stand at the state's poses; `goal` is the
    /// goal a steered skill's action is expressed towards. `Err` says why the action gives
    /// no effect to plan with: the hand could not follow it, an object left its table.
    fn simulate(
        &self,
        skill: &PlanningSkill,
        scene: &SceneInstance,
        objects: &[String],
        goal: Option<[f64; 2]>,
        action: &[f32],
    ) -> Result<Vec<Isometry3<f64>>, String>;
}

/// An [`ActionSimulator`] shared by the planner's streams.
#[derive(Clone)]
pub struct SharedSimulator(pub Arc<dyn ActionSimulator>);

impl fmt::Debug for SharedSimulator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SharedSimulator")
    }
}

/// The goal part and the action part of an SB sub-goal `x_g` (the goal first, for a
/// steered skill).
pub fn split_sample<'a>(skill: &PlanningSkill, x_g: &'a [f64]) -> (Option<[f64; 2]>, &'a [f64]) {
    if skill.spec.steered && x_g.len() >= 2 {
        (Some([x_g[0], x_g[1]]), &x_g[2..])
    } else {
        (None, x_g)
    }
}

/// Batch `batch` of SB's samples for `state`: [`SB_BATCH`] uniform draws (seeded by the
/// state and the batch, so a plan is reproducible), each simulated; those the cell could
/// carry out with nothing off its table and, for a push, whose push the arm can make from
/// home and back (as HB's pushes must), those after which the next action (the Pick of the
/// target) can be made first. Each is taken as certain (η 1): SB does not observe its
/// effects.
pub(crate) fn sampled_sub_goals(
    geometry: &SceneGeometry,
    skill: &PlanningSkill,
    state: &SkillState,
    simulator: &dyn ActionSimulator,
    batch: usize,
) -> Vec<RankedSubGoal> {
    let target = skill.spec.target_index;
    let scene = scene_in_state(geometry, state);
    let mut hasher = std::hash::DefaultHasher::new();
    for x in &state.vector {
        x.to_bits().hash(&mut hasher);
    }
    batch.hash(&mut hasher);
    let mut rng = ChaCha8Rng::seed_from_u64(hasher.finish());
    // A push's frame: where the target stands and the top it stands on, the same for every
    // sample. A target on no table gets no push.
    let push = match &skill.manifest.motion {
        Some(MotionSpec::EdgePush(motion)) => {
            let before = state.poses[target];
            let Some(object) = scene.object(&state.objects[target]) else {
                return Vec::new();
            };
            let Some(table) = table_under(&geometry.surfaces, &object.shape, &before) else {
                return Vec::new();
            };
            Some((
                motion,
                object,
                before.translation.vector,
                table.frame.translation.z,
            ))
        }
        Some(MotionSpec::Sweep(_)) | None => None,
    };
    let action_space = &skill.manifest.spaces.action;
    let goal_space = &skill.manifest.spaces.goal;
    let mut found = Vec::new();
    let mut refused = Vec::new();
    for _ in 0..SB_BATCH {
        let mut uniform = |low: &[f64], high: &[f64]| -> Vec<f64> {
            low.iter()
                .zip(high)
                .map(|(&lo, &hi)| {
                    if hi > lo {
                        rng.random_range(lo..=hi)
                    } else {
                        lo
                    }
                })
                .collect()
        };
        let goal = skill.spec.steered.then(|| {
            let g = uniform(goal_space.low(), goal_space.high());
            [g[0], g[1]]
        });
        let action = uniform(action_space.low(), action_space.high());
        let action32: Vec<f32> = action.iter().map(|&a| a as f32).collect();
        let poses = match simulator.simulate(skill, &scene, &state.objects, goal, &action32) {
            Ok(p) => p,
            Err(why) => {
                refused.push(why);
                continue;
            }
        };
        let effect = skill.state_of(&poses);
        if let Some((motion, object, centre, top_z)) = push {
            let (from, to) = motion.push_line(
                &action32,
                [centre.x, centre.y],
                object.shape.footprint_radius(),
            );
            if !arm_can_push(&scene, geometry, motion, &object.name, top_z, from, to) {
                continue;
            }
        }
        let mut sub_goal: Vec<f64> = goal.map(Vec::from).unwrap_or_default();
        sub_goal.extend(action.iter().map(|&a| f64::from(a as f32)));
        let pick_after = next_pick_possible(geometry, state, &effect, target);
        found.push((
            pick_after,
            RankedSubGoal {
                sub_goal,
                effect,
                optimism: 1.0,
                success_rate: 1.0,
                distance: 0.0,
            },
        ));
    }
    // Those after which the target can be picked first; the others the plan may follow with
    // another action (a push too short to bring the rim over the edge, pushed again).
    found.sort_by_key(|(pick_after, _)| !pick_after);
    tracing::debug!(
        skill = skill.name(),
        objects = ?state.objects,
        batch,
        found = found.len(),
        pick_after = found.iter().filter(|(p, _)| *p).count(),
        refused = refused.len(),
        first_refusal = refused.first().map(String::as_str),
        "SB samples"
    );
    found.into_iter().map(|(_, r)| r).collect()
}
