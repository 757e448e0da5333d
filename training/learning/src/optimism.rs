//! Is σ's optimism η(x_g | x) a probability? For fresh initial states of the scenario, σ
//! (built from the dataset) picks the most optimistic sub-goal under the predicate "a top
//! grasp of the cup at the effect state is reachable by IK" (the next Pick's); the policy is
//! then run towards that sub-goal R times, hidden parameters redrawn, and the share of
//! effect states that satisfy the predicate is measured beside the predicted η. The
//! predicate is the one σ maximised, for the case's own cup: a rollout that drew another
//! cup size is judged for the case's, or a cup too wide for a top grasp (η = 0, rightly)
//! would count as grasped whenever its rollout drew a narrower one.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use orl_robot_model::{IkOptions, JointVector, Panda};
use orl_scenario::{Scenario, SceneInstance, Shape};
use orl_skill_envs::{RetrieveConfig, RetrieveEnv};
use orl_skills::SubGoalGenerator;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::datagen::{retrieve_state, retrieve_state_space, scene_state, with_hidden_parameters};
use crate::evaluate::{Actor, parallel_jobs, run_episode, skill_error};
use orl_grasps::GraspKind;
use orl_grasps::{HandGeometry, grasps};

/// IK as the planner's `inverse-kinematics` stream calls it (seeded at home, one solution,
/// no random restarts), for the robot of a scene: what the next action's predicates ask.
#[derive(Debug, Clone)]
pub(crate) struct StreamIk {
    panda: Panda,
    base: Isometry3<f64>,
    home: JointVector,
}

impl StreamIk {
    /// The robot of `scene` (its URDF when it names one).
    pub(crate) fn of_scene(scene: &SceneInstance) -> Result<Self, TrainError> {
        let panda = match &scene.robot.urdf {
            Some(path) => Panda::from_urdf_file(path)
                .map_err(|e| TrainError::Data(format!("{}: {e}", path.display())))?,
            None => Panda::new(),
        };
        Ok(Self {
            panda,
            base: scene.robot.base,
            home: scene.robot.home,
        })
    }

    pub(crate) fn panda(&self) -> &Panda {
        &self.panda
    }

    /// True when the world TCP pose `tcp` has an IK solution within the joint limits free
    /// of self-collision with the fingers `finger` open (each, m).
    pub(crate) fn reaches(&self, tcp: &Isometry3<f64>, finger: f64) -> bool {
        let opts = IkOptions::analytic_near(self.home, 1);
        self.panda
            .inverse_kinematics(&(self.base.inverse() * tcp), &opts)
            .is_ok_and(|qs| qs.iter().any(|q| !self.panda.in_self_collision(q, finger)))
    }
}

/// The Pick predicate on Retrieve's states: some top grasp of the cup, at the state's cup
/// pose, and its pre-grasp (the approach's start) are reachable by [`StreamIk`];
/// collisions with the tables and the bar are left to the planner.
#[derive(Debug, Clone)]
pub struct TopGraspReachable {
    ik: StreamIk,
    hand: HandGeometry,
    table_top: f64,
}

impl TopGraspReachable {
    /// The predicate for the robot of `scene`, the cup resting on `config.object`'s table.
    pub fn new(scene: &SceneInstance, config: &RetrieveConfig) -> Result<Self, TrainError> {
        let table_top = scene
            .object(&config.object)
            .and_then(|o| scene.table(&o.support))
            .map(orl_scenario::Table::top_z)
            .ok_or_else(|| TrainError::Data(format!("no object `{}` on a table", config.object)))?;
        Ok(Self {
            ik: StreamIk::of_scene(scene)?,
            hand: HandGeometry::default(),
            table_top,
        })
    }

    /// True when a cup of `shape` at the cup pose of `state` (`[.., cup_x, cup_y, cup_yaw]`)
    /// can be grasped from the top.
    pub fn holds(&self, state: &[f64], shape: &Shape) -> bool {
        let pose = Isometry3::from_parts(
            Translation3::new(state[3], state[4], self.table_top + shape.half_height()),
            UnitQuaternion::from_euler_angles(0.0, 0.0, state[5]),
        );
        let finger = 0.5 * self.hand.max_width;
        grasps(shape, &self.hand)
            .iter()
            .filter(|g| g.kind == GraspKind::Top)
            .any(|g| {
                self.ik.reaches(&g.tcp_pose(&pose), finger)
                    && self.ik.reaches(&g.pregrasp_pose(&pose), finger)
            })
    }
}

/// Settings of the measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimismConfig {
    /// Fresh initial states (M), drawn from the scenario.
    pub initial_states: usize,
    /// Executions per chosen sub-goal (R), hidden parameters redrawn.
    pub rollouts: usize,
    /// Neighbours σ looks at (the manifest's k).
    pub k: usize,
    /// Bins of predicted optimism for the calibration table.
    pub bins: usize,
    /// Seed of the initial states and rollouts.
    pub seed: u64,
}

impl Default for OptimismConfig {
    fn default() -> Self {
        Self {
            initial_states: 100,
            rollouts: 10,
            k: 10,
            bins: 5,
            seed: 0,
        }
    }
}

/// One fresh initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimismCase {
    /// x0.
    pub initial_state: Vec<f64>,
    /// σ's choice, `None` when no neighbouring pair ever succeeded.
    pub sub_goal: Option<Vec<f64>>,
    /// η of the choice.
    pub predicted: Option<f64>,
    /// σ's neighbourhood share ([`SubGoalGenerator::neighbourhood_share`]): the rate to
    /// expect of a policy that does not pursue the chosen sub-goal.
    #[serde(default)]
    pub expected: Option<f64>,
    /// Share of the rollouts whose effect state satisfied the predicate.
    pub measured: Option<f64>,
    /// Share of the rollouts that reached the sub-goal.
    pub success_rate: Option<f64>,
}

/// A calibration bin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationBin {
    /// Range of predicted η.
    pub range: [f64; 2],
    /// Cases whose η fell in it.
    pub cases: usize,
    /// Their mean η.
    pub mean_predicted: Option<f64>,
    /// Their mean measured rate.
    pub mean_measured: Option<f64>,
}

/// The measurement's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimismReport {
    /// The settings.
    pub config: OptimismConfig,
    /// Cases for which σ returned a sub-goal.
    pub answered: usize,
    /// Mean η over the answered cases.
    pub mean_predicted: Option<f64>,
    /// Mean neighbourhood share over the answered cases.
    #[serde(default)]
    pub mean_expected: Option<f64>,
    /// Mean measured predicate rate over the answered cases.
    pub mean_measured: Option<f64>,
    /// Mean success rate of the rollouts over the answered cases.
    pub mean_success_rate: Option<f64>,
    /// Mean |η - measured| over the answered cases.
    pub mean_absolute_error: Option<f64>,
    /// Calibration table.
    pub bins: Vec<CalibrationBin>,
    /// Every case.
    pub cases: Vec<OptimismCase>,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Seed of fresh initial state `i`.
pub fn case_seed(seed: u64, i: usize) -> u64 {
    orl_skill_envs::episode_seed(seed, usize::MAX - 2, i as u64)
}

/// Runs the measurement: `make` builds one environment and actor per worker.
pub fn measure_optimism<A, M>(
    scenario: &Scenario,
    generator: &SubGoalGenerator,
    config: &OptimismConfig,
    env_config: &RetrieveConfig,
    workers: usize,
    make: M,
) -> Result<OptimismReport, TrainError>
where
    A: Actor,
    M: Fn() -> Result<(RetrieveEnv, A), TrainError> + Sync,
{
    let nominal = scenario.nominal();
    let predicate = TopGraspReachable::new(&nominal, env_config)?;
    let shape_of = |scene: &SceneInstance| {
        scene
            .object(&env_config.object)
            .map(|o| o.shape)
            .ok_or_else(|| TrainError::Data(format!("no object `{}`", env_config.object)))
    };
    // σ's choices first (cheap, sequential), then every rollout in parallel.
    let mut choices = Vec::with_capacity(config.initial_states);
    let space = retrieve_state_space(&RetrieveEnv::new(scenario.clone(), env_config.clone())?);
    for i in 0..config.initial_states {
        let scene = scenario
            .instantiate(case_seed(config.seed, i))
            .map_err(orl_skill_envs::EnvError::from)?;
        let x0 = scene_state(&scene, env_config, &space)?;
        let shape = shape_of(&scene)?;
        let choice = OptimismChoice::of(generator, x0, config.k, |x| predicate.holds(x, &shape))?;
        choices.push((scene, choice));
    }
    let jobs: Vec<(usize, usize)> = choices
        .iter()
        .enumerate()
        .filter(|(_, c)| c.1.choice.is_some())
        .flat_map(|(i, _)| (0..config.rollouts).map(move |r| (i, r)))
        .collect();
    let outcomes = parallel_jobs(
        jobs.len(),
        workers,
        "optimism",
        "rollouts",
        make,
        |(env, actor), k| {
            let (i, r) = jobs[k];
            let (scene, choice) = &choices[i];
            let goal = &choice.choice.as_ref().expect("filtered").0;
            // The predicate σ maximised: this case's cup, whatever size the rollout drew.
            let shape = shape_of(scene)?;
            let hidden = orl_skill_envs::episode_seed(case_seed(config.seed, i), 1 + r, 0);
            let scene = with_hidden_parameters(scenario, scene, env_config, hidden)?;
            let first = env.reset_to(scene, [goal[0], goal[1]])?;
            let result = run_episode(env, actor, first)?;
            let bar = result
                .effect
                .tool
                .ok_or_else(|| TrainError::Data("Retrieve's effect has no bar pose".into()))?;
            let effect = retrieve_state(&bar, &result.effect.object, &space);
            Ok((i, predicate.holds(&effect, &shape), result.success))
        },
    )?;
    let choices = choices.into_iter().map(|(_, c)| c).collect();
    Ok(optimism_report(config, choices, outcomes))
}

/// σ's answer for one fresh initial state.
pub(crate) struct OptimismChoice {
    /// x0.
    pub initial_state: Vec<f64>,
    /// The most optimistic sub-goal with its η, if any.
    pub choice: Option<(Vec<f64>, f64)>,
    /// The neighbourhood share under the same predicate.
    pub expected: Option<f64>,
}

impl OptimismChoice {
    /// σ's answers for `x0` with `k` neighbours under `predicate`.
    pub fn of(
        generator: &SubGoalGenerator,
        x0: Vec<f64>,
        k: usize,
        mut predicate: impl FnMut(&[f64]) -> bool,
    ) -> Result<Self, TrainError> {
        let choice = generator
            .most_optimistic(&x0, k, &mut predicate)
            .map_err(skill_error)?
            .map(|o| (o.substitution.sub_goal().to_vec(), o.optimism));
        let expected = generator
            .neighbourhood_share(&x0, k, predicate)
            .map_err(skill_error)?;
        Ok(Self {
            initial_state: x0,
            choice,
            expected,
        })
    }
}

/// The report of σ's `choices` per fresh initial state (x0 and the chosen sub-goal with its
/// η, if any) and the rollouts' `outcomes` (case, predicate held, skill succeeded).
pub(crate) fn optimism_report(
    config: &OptimismConfig,
    choices: Vec<OptimismChoice>,
    outcomes: Vec<(usize, bool, bool)>,
) -> OptimismReport {
    let mut cases: Vec<OptimismCase> = choices
        .iter()
        .map(|c| OptimismCase {
            initial_state: c.initial_state.clone(),
            sub_goal: c.choice.as_ref().map(|c| c.0.clone()),
            predicted: c.choice.as_ref().map(|c| c.1),
            expected: c.expected,
            measured: None,
            success_rate: None,
        })
        .collect();
    let mut tallies = vec![(0usize, 0usize, 0usize); cases.len()];
    for (i, holds, success) in outcomes {
        tallies[i].0 += 1;
        tallies[i].1 += usize::from(holds);
        tallies[i].2 += usize::from(success);
    }
    for (case, (n, holds, ok)) in cases.iter_mut().zip(tallies) {
        if n > 0 {
            case.measured = Some(holds as f64 / n as f64);
            case.success_rate = Some(ok as f64 / n as f64);
        }
    }
    let answered: Vec<&OptimismCase> = cases.iter().filter(|c| c.measured.is_some()).collect();
    let bins = (0..config.bins.max(1))
        .map(|b| {
            let w = 1.0 / config.bins.max(1) as f64;
            let range = [b as f64 * w, (b + 1) as f64 * w];
            let last = b + 1 == config.bins.max(1);
            let inside: Vec<&&OptimismCase> = answered
                .iter()
                .filter(|c| {
                    let p = c.predicted.expect("answered");
                    p >= range[0] && (p < range[1] || (last && p <= range[1]))
                })
                .collect();
            CalibrationBin {
                range,
                cases: inside.len(),
                mean_predicted: mean(inside.iter().filter_map(|c| c.predicted)),
                mean_measured: mean(inside.iter().filter_map(|c| c.measured)),
            }
        })
        .collect();
    OptimismReport {
        config: config.clone(),
        answered: answered.len(),
        mean_predicted: mean(answered.iter().filter_map(|c| c.predicted)),
        mean_expected: mean(answered.iter().filter_map(|c| c.expected)),
        mean_measured: mean(answered.iter().filter_map(|c| c.measured)),
        mean_success_rate: mean(answered.iter().filter_map(|c| c.success_rate)),
        mean_absolute_error: mean(
            answered
                .iter()
                .map(|c| (c.predicted.expect("answered") - c.measured.expect("answered")).abs()),
        ),
        bins,
        cases,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> SceneInstance {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios/retrieve-released.toml");
        Scenario::load(path).unwrap().nominal()
    }

    /// A cup near the robot is graspable from the top, one beyond the arm's reach is not,
    /// and a cup too wide for the open hand has no top grasp at all.
    #[test]
    fn the_pick_predicate_follows_reach_and_width() {
        let scene = scene();
        let p = TopGraspReachable::new(&scene, &RetrieveConfig::default()).unwrap();
        let cup = scene.object("cup").unwrap().shape;
        assert!(p.holds(&[0.45, 0.0, 0.0, 0.5, 0.05, 0.3], &cup));
        assert!(!p.holds(&[0.45, 0.0, 0.0, 1.2, 0.0, 0.0], &cup));
        let wide = Shape::Cuboid {
            half_extents: nalgebra::Vector3::new(0.05, 0.05, 0.03),
        };
        assert!(!p.holds(&[0.45, 0.0, 0.0, 0.5, 0.05, 0.3], &wide));
    }
}
