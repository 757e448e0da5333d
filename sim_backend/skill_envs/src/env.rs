//! The environment interface the learners and the data generator use.

use std::ops::Range;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::space::BoxSpace;

/// How the manipulator that slides or pushes is simulated. The objects and tables are
/// always rapier bodies; only the effector differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExecutionMode {
    /// The effector is one kinematic rapier body moved along the straight line at constant
    /// speed: the held bar (Retrieve) or the closed fingers' box (EdgePush). No arm, no IK.
    /// For training: tens of times faster than [`ExecutionMode::Arm`].
    #[default]
    Kinematic,
    /// [`ExecutionMode::Kinematic`], but an action the hand could not carry out within the
    /// Panda's reach is refused as the arm would fail it (an execution failure, the episode
    /// truncated): the hand's TCP must have an IK solution along the whole line, with the
    /// grasp of the bar the arm mode would take. Kinematic speed, the arm's workspace.
    KinematicInReach,
    /// The whole Panda in `orl_sim_world::SimWorld`: the arm follows the same straight line
    /// through differential IK at 1 kHz under the Franka's joint-limit reflexes, grasps the
    /// bar with the simulated hand (a real grasp, not an attachment by fiat) and goes home
    /// between actions. For evaluating policies trained kinematically.
    Arm,
}

impl std::str::FromStr for ExecutionMode {
    type Err = String;

    /// The configuration files' names: `kinematic`, `kinematic_in_reach`, `arm`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "kinematic" => Ok(Self::Kinematic),
            "kinematic_in_reach" => Ok(Self::KinematicInReach),
            "arm" => Ok(Self::Arm),
            _ => Err(format!(
                "execution mode `{s}`: expected kinematic, kinematic_in_reach or arm"
            )),
        }
    }
}

/// The state a skill leaves behind: what the dataset generator records as the effect
/// state `x̂_g` (poses straight from the simulator, never set by hand).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectState {
    /// World pose of the manipulated object (the cup of Retrieve, the plate of EdgePush).
    pub object: Isometry3<f64>,
    /// World pose of the tool (the bar of Retrieve); `None` for EdgePush.
    pub tool: Option<Isometry3<f64>>,
    /// The sub-goal `x_g` of the episode: the object's goal position in the table plane.
    pub goal: Option<[f64; 2]>,
}

/// Tilt of an object's up axis beyond which it counts as tipped over, degrees.
pub const TOPPLED_TILT_DEG: f64 = 30.0;

/// What one step reports besides the observation and reward.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepInfo {
    /// The skill's effect was achieved (Retrieve: the object within the goal tolerance;
    /// EdgePush: an edge grasp is collision free, and the goal reached if one is set).
    pub success: bool,
    /// The object or the tool left the table (fell below its top).
    pub off_table: bool,
    /// The object lies tipped over (Retrieve: its up axis more than [`TOPPLED_TILT_DEG`]
    /// from the vertical): like off the table, a failure no later step undoes, since
    /// what follows the skill grasps it from above.
    #[serde(default)]
    pub toppled: bool,
    /// Why the arm could not carry out the action ([`ExecutionMode::Arm`]: an unreachable
    /// pose, a reflex, a failed grasp; [`ExecutionMode::KinematicInReach`]: a pose out of
    /// reach). The episode is truncated.
    pub execution_failure: Option<String>,
    /// Steps taken in this episode, this one included.
    pub episode_step: u32,
    /// Simulated time of this step's motion and settling, s.
    pub sim_time: f64,
    /// The state after this step.
    pub effect: EffectState,
}

/// One transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Flat observation after the action (see [`Env::observation_space`]).
    pub observation: Vec<f32>,
    /// The reward of this transition.
    pub reward: f32,
    /// The episode ended in the MDP: success or failure.
    pub terminated: bool,
    /// The episode was cut: step limit reached, or the arm failed to execute.
    pub truncated: bool,
    /// Success, failure causes and the effect state.
    pub info: StepInfo,
}

/// Why an environment refused a call.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // The messages say what each variant and field is.
pub enum EnvError {
    #[error("action has {got} elements, the action space has {expected}")]
    ActionLength { expected: usize, got: usize },
    #[error("action element {index} = {value} is outside [{low}, {high}] or not finite")]
    ActionOutOfBounds {
        index: usize,
        value: f32,
        low: f32,
        high: f32,
    },
    #[error("step called before reset, or after the episode ended")]
    NotRunning,
    #[error("configuration field `{field}` = {value}: {reason}")]
    Config {
        field: &'static str,
        value: String,
        reason: String,
    },
    #[error("scenario `{scenario}`: {message}")]
    Scene { scenario: String, message: String },
    /// The scene already has what the skill is for (EdgePush: the object is graspable
    /// before any push); callers that draw scenes redraw on it.
    #[error("scenario `{scenario}`: `{object}` is graspable at the start already")]
    GraspableAtStart { scenario: String, object: String },
    /// A drawn start where the skill's object overlaps another object on its table (after
    /// a caller moved it there); callers that draw scenes redraw on it.
    #[error("scenario `{scenario}`: `{object}` overlaps `{other}` at the start")]
    OverlapAtStart {
        scenario: String,
        object: String,
        other: String,
    },
    #[error(transparent)]
    Scenario(#[from] orl_scenario::ScenarioError),
    #[error("simulator: {0}")]
    Sim(#[from] orl_sim_world::SimError),
    #[error("vectorised environments disagree: {0}")]
    Mismatch(String),
    #[error("thread pool: {0}")]
    ThreadPool(String),
}

impl EnvError {
    /// True for a drawn start the skill cannot begin from as it stands
    /// ([`EnvError::GraspableAtStart`], [`EnvError::OverlapAtStart`]): callers that draw
    /// scenes draw again.
    pub fn redraws(&self) -> bool {
        matches!(
            self,
            EnvError::GraspableAtStart { .. } | EnvError::OverlapAtStart { .. }
        )
    }
}

/// A skill environment with Gymnasium's contract, over flat `f32` vectors.
///
/// `reset(seed)` draws a whole episode (scene from the scenario's randomisation ranges,
/// sub-goal, sensor noise) from `seed` alone: the same seed gives a bit-identical
/// trajectory for the same actions, on any thread.
pub trait Env: Send {
    /// Shape and bounds of the observation (flat, row-major).
    fn observation_space(&self) -> &BoxSpace;
    /// Shape and bounds of the action; actions outside them are refused.
    fn action_space(&self) -> &BoxSpace;
    /// Starts an episode drawn from `seed`; returns its first observation.
    fn reset(&mut self, seed: u64) -> Result<Vec<f32>, EnvError>;
    /// Carries out one action of the running episode.
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError>;
    /// The current state, as the effect state of the dataset; `None` before a reset.
    fn effect_state(&self) -> Option<EffectState>;
    /// Where a goal-conditioned environment keeps its goal in the observation, for
    /// hindsight relabelling; `None` (the default) for an environment without one.
    fn goal_layout(&self) -> Option<GoalLayout> {
        None
    }
    /// A scripted expert's action for the running episode (in the action space), for
    /// seeding a learner's replay buffer; `None` (the default) where there is none.
    fn demonstration(&self) -> Option<Vec<f32>> {
        None
    }
}

/// A goal-conditioned observation: the goal and the quantity compared with it lie in
/// fixed elements, and the reward is a function of their distance (plus failures that no
/// goal undoes). Learners use it to relabel a transition with a goal that was achieved
/// later in the episode (hindsight experience replay, Andrychowicz et al. 2017).
#[derive(Debug, Clone)]
pub struct GoalLayout {
    /// Elements of the observation holding the goal.
    pub goal: Range<usize>,
    /// Elements of the observation holding what the goal is compared with (same length).
    pub achieved: Range<usize>,
    /// Goal reached when the Euclidean distance is at most this.
    pub tolerance: f32,
    /// Reward of a transition that reaches the goal (terminated).
    pub success_reward: f32,
    /// Reward of a transition that neither reaches the goal nor fails.
    pub step_cost: f32,
    /// Recomputes the observation's elements that derive from the goal (features in the
    /// goal's frame), after the goal was replaced.
    pub derive: Option<Derive>,
}

type DeriveFn = dyn Fn(&mut [f32]) + Send + Sync;

/// A function recomputing an observation's goal-derived elements in place.
#[derive(Clone)]
pub struct Derive(std::sync::Arc<DeriveFn>);

impl Derive {
    /// Wraps `f`.
    pub fn new(f: impl Fn(&mut [f32]) + Send + Sync + 'static) -> Self {
        Self(std::sync::Arc::new(f))
    }
}

impl std::fmt::Debug for Derive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Derive(..)")
    }
}

impl GoalLayout {
    /// The goal an observation achieves.
    pub fn achieved_goal<'a>(&self, observation: &'a [f32]) -> &'a [f32] {
        &observation[self.achieved.clone()]
    }

    /// `observation` with its goal replaced by `goal`.
    pub fn with_goal(&self, observation: &[f32], goal: &[f32]) -> Vec<f32> {
        let mut out = observation.to_vec();
        out[self.goal.clone()].copy_from_slice(goal);
        if let Some(derive) = &self.derive {
            (derive.0)(&mut out);
        }
        out
    }

    /// Reward and termination of a transition ending in `next_observation` had the goal
    /// been `goal`; `failed` (the object fell) keeps `failed_reward` and terminates whatever
    /// the goal.
    pub fn reward(
        &self,
        next_observation: &[f32],
        goal: &[f32],
        failed: bool,
        failed_reward: f32,
    ) -> (f32, bool) {
        if failed {
            return (failed_reward, true);
        }
        let d2: f32 = self
            .achieved_goal(next_observation)
            .iter()
            .zip(goal)
            .map(|(a, g)| (a - g) * (a - g))
            .sum();
        if d2.sqrt() <= self.tolerance {
            (self.success_reward, true)
        } else {
            (-self.step_cost, false)
        }
    }
}
