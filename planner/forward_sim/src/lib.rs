//! SB's effect model (the paper's sampling-based baseline): a sampled skill action carried
//! out in the rapier cell the skill was trained in, from the state the plan reaches, and the
//! poses the physics leaves the skill's objects in.
//!
//! The cell is the training environment's (`orl-skill-envs`) with the settings of the
//! bundle's `recipe.json` (masses, frictions and settling as trained), in
//! [`ExecutionMode::KinematicInReach`]: the effector moves along the action's lines, and a
//! motion the hand could not follow within the Panda's reach is refused before anything
//! moves. What an action means (the push's start radius and length, the sweep's ranges and
//! speeds) is the bundle's `[motion]` table, the same the arm's execution reads, so the
//! action simulated is the action carried out.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::Isometry3;
use orl_domain::sampled::{ActionSimulator, SharedSimulator};
use orl_domain::skill_actions::PlanningSkill;
use orl_scenario::{Scenario, SceneInstance};
use orl_skill_envs::{
    EdgePushConfig, EdgePushEnv, EffectorSpeed, Env, ExecutionMode, RetrieveConfig, RetrieveEnv,
};
use orl_skills::MotionSpec;

/// Why a skill cannot be simulated.
#[derive(Debug, thiserror::Error)]
pub enum ForwardSimError {
    #[error("{}: {reason}", file.display())]
    Recipe { file: PathBuf, reason: String },
    #[error("skill `{skill}` ({}): {reason}", bundle.display())]
    Skill {
        skill: String,
        bundle: PathBuf,
        reason: String,
    },
}

/// The environment one skill's actions are simulated in.
#[derive(Debug, Clone)]
enum SkillCell {
    EdgePush(EdgePushConfig),
    Retrieve(RetrieveConfig),
}

/// [`ActionSimulator`] over the training environments, one per skill of the planner.
#[derive(Debug)]
pub struct CellSimulator {
    scenario: Scenario,
    cells: HashMap<String, SkillCell>,
}

impl CellSimulator {
    /// The cells of `skills` in `scenario`: each bundle's `recipe.json` environment, its
    /// motion taken from the bundle's `[motion]` table. A bundle without a recipe, or whose
    /// recipe's action disagrees with its `[motion]`, is refused with the file.
    pub fn open(
        scenario: &Scenario,
        skills: &[Arc<PlanningSkill>],
    ) -> Result<Self, ForwardSimError> {
        let mut cells = HashMap::new();
        for skill in skills {
            let cell = cell_of(skill)?;
            cells.insert(skill.name().to_lowercase(), cell);
        }
        Ok(Self {
            scenario: scenario.clone(),
            cells,
        })
    }

    /// [`CellSimulator::open`], shared as the planner's streams take it.
    pub fn shared(
        scenario: &Scenario,
        skills: &[Arc<PlanningSkill>],
    ) -> Result<SharedSimulator, ForwardSimError> {
        Ok(SharedSimulator(Arc::new(Self::open(scenario, skills)?)))
    }
}

fn cell_of(skill: &PlanningSkill) -> Result<SkillCell, ForwardSimError> {
    let dir = &skill.manifest.dir;
    let file = dir.join("recipe.json");
    let refuse = |reason: String| ForwardSimError::Recipe {
        file: file.clone(),
        reason,
    };
    let text = std::fs::read_to_string(&file).map_err(|e| {
        refuse(format!(
            "cannot read it ({e}); SB simulates a skill in the environment its recipe names"
        ))
    })?;
    let recipe: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| refuse(format!("not JSON: {e}")))?;
    let env = recipe
        .get("env")
        .cloned()
        .ok_or_else(|| refuse("no `env` field".into()))?;
    let skill_error = |reason: String| ForwardSimError::Skill {
        skill: skill.name().to_string(),
        bundle: dir.clone(),
        reason,
    };
    match &skill.manifest.motion {
        Some(MotionSpec::EdgePush(motion)) => {
            let mut config: EdgePushConfig = serde_json::from_value(env)
                .map_err(|e| refuse(format!("`env` is no EdgePush environment: {e}")))?;
            config.mode = ExecutionMode::KinematicInReach;
            config.push_radius = motion.push_radius;
            config.max_push = motion.max_push;
            config.max_steps = motion.max_steps;
            config.speed = EffectorSpeed {
                linear: motion.speed,
                ramp: motion.ramp,
                ..config.speed
            };
            // The environment's pusher and start clearance are its constants: the bundle
            // must have been written with them.
            let made = EdgePushEnv::motion_of(&config);
            if made != *motion {
                return Err(skill_error(format!(
                    "its [motion] {motion:?} is not the push its environment makes \
                     {made:?}"
                )));
            }
            Ok(SkillCell::EdgePush(config))
        }
        Some(MotionSpec::Sweep(motion)) => {
            let mut config: RetrieveConfig = serde_json::from_value(env)
                .map_err(|e| refuse(format!("`env` is no Retrieve environment: {e}")))?;
            config.mode = ExecutionMode::KinematicInReach;
            config.sweep = motion.space();
            config.speed = EffectorSpeed {
                linear: motion.speed,
                yaw: motion.yaw_rate,
                ramp: motion.ramp,
            };
            if skill.spec.objects != 2 {
                return Err(skill_error(format!(
                    "a sweep moves a tool and a target, the skill takes {} object(s)",
                    skill.spec.objects
                )));
            }
            Ok(SkillCell::Retrieve(config))
        }
        None => Err(skill_error(
            "its bundle has no [motion] table: nothing says what an action does".into(),
        )),
    }
}

impl ActionSimulator for CellSimulator {
    fn simulate(
        &self,
        skill: &PlanningSkill,
        scene: &SceneInstance,
        objects: &[String],
        goal: Option<[f64; 2]>,
        action: &[f32],
    ) -> Result<Vec<Isometry3<f64>>, String> {
        let cell = self
            .cells
            .get(&skill.name().to_lowercase())
            .ok_or_else(|| format!("no cell for skill `{}`", skill.name()))?;
        let target = skill.spec.target_index;
        let env_error = |e: orl_skill_envs::EnvError| e.to_string();
        let step = match cell {
            SkillCell::EdgePush(config) => {
                let config = EdgePushConfig {
                    object: objects[target].clone(),
                    ..config.clone()
                };
                let mut env = EdgePushEnv::new(self.scenario.clone(), config).map_err(env_error)?;
                env.reset_to(scene.clone(), None, 0).map_err(env_error)?;
                env.step(action).map_err(env_error)?
            }
            SkillCell::Retrieve(config) => {
                let goal = goal.ok_or("a steered skill's action needs its goal")?;
                let config = RetrieveConfig {
                    object: objects[target].clone(),
                    tool: objects[1 - target].clone(),
                    ..config.clone()
                };
                let mut env = RetrieveEnv::new(self.scenario.clone(), config).map_err(env_error)?;
                env.reset_to(scene.clone(), goal).map_err(env_error)?;
                env.step(action).map_err(env_error)?
            }
        };
        if let Some(failure) = step.info.execution_failure {
            return Err(failure);
        }
        if step.info.off_table {
            return Err("an object left its table".into());
        }
        let effect = step.info.effect;
        (0..objects.len())
            .map(|i| {
                if i == target {
                    Ok(effect.object)
                } else {
                    effect
                        .tool
                        .ok_or_else(|| "the cell reports no tool pose".to_string())
                }
            })
            .collect()
    }
}
