//! The sub-goal dataset of Retrieve (paper, section III-C): `pairs` random (x0, x_g) pairs,
//! `episodes_per_pair` episodes each, recording the effect state x̂_g and the success s.
//!
//! Pair `i` is drawn from its own seed: a scene of the scenario (the cup's position redrawn
//! from the wider [`DataConfig::cup_x`] / [`DataConfig::cup_y`] ranges when given, so the
//! data holds failures too), and a goal by [`RetrieveEnv::draw_goal`]. Episode `j` of the
//! pair keeps the poses of x0 but redraws the hidden parameters (the cup's size and every
//! friction) from a second scene of its own seed. Every pair depends on its seeds alone:
//! the dataset is the same for any number of workers, and a generation stopped after a
//! flush continues where it stopped.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use orl_scenario::{Scenario, SceneInstance};
use orl_skill_envs::{BoxSpace, RetrieveConfig, RetrieveEnv};
use orl_skills::{DatasetShape, DatasetWriter, EpisodeOutcome, SubGoalDataset};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::evaluate::{Actor, parallel_jobs, run_episode, skill_error};

/// Elements of Retrieve's state: `[bar_x, bar_y, bar_yaw, cup_x, cup_y, cup_yaw]`.
pub const RETRIEVE_STATE_DIM: usize = 6;
/// Elements of Retrieve's goal: the cup's `[x, y]`.
pub const RETRIEVE_GOAL_DIM: usize = 2;

/// Retrieve's state space: the first six elements of [`RetrieveEnv`]'s observation, with
/// its bounds.
pub fn retrieve_state_space(env: &RetrieveEnv) -> BoxSpace {
    use orl_skill_envs::Env;
    let obs = env.observation_space();
    BoxSpace::vector(
        &(0..RETRIEVE_STATE_DIM)
            .map(|i| (obs.low[i], obs.high[i]))
            .collect::<Vec<_>>(),
    )
}

/// Retrieve's goal space: the observation's goal elements.
pub fn retrieve_goal_space(env: &RetrieveEnv) -> BoxSpace {
    use orl_skill_envs::Env;
    let obs = env.observation_space();
    BoxSpace::vector(
        &(RETRIEVE_STATE_DIM..RETRIEVE_STATE_DIM + RETRIEVE_GOAL_DIM)
            .map(|i| (obs.low[i], obs.high[i]))
            .collect::<Vec<_>>(),
    )
}

/// Yaw of a pose's x axis in the table plane.
pub(crate) fn yaw_of(pose: &Isometry3<f64>) -> f64 {
    let x = pose.rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// The state vector of a bar and a cup pose, clamped into `space` like the observation.
pub fn retrieve_state(bar: &Isometry3<f64>, cup: &Isometry3<f64>, space: &BoxSpace) -> Vec<f64> {
    let raw = [
        bar.translation.x,
        bar.translation.y,
        orl_skills::retrieve::fold_half_turn(yaw_of(bar)),
        cup.translation.x,
        cup.translation.y,
        orl_skills::retrieve::fold_half_turn(yaw_of(cup)),
    ];
    raw.iter()
        .enumerate()
        .map(|(i, v)| v.clamp(f64::from(space.low[i]), f64::from(space.high[i])))
        .collect()
}

/// The x0 of a scene.
pub fn scene_state(
    scene: &SceneInstance,
    config: &RetrieveConfig,
    space: &BoxSpace,
) -> Result<Vec<f64>, TrainError> {
    let pose = |name: &str| {
        scene
            .object(name)
            .map(|o| o.pose)
            .ok_or_else(|| TrainError::Data(format!("scene `{}` has no `{name}`", scene.scenario)))
    };
    Ok(retrieve_state(
        &pose(&config.tool)?,
        &pose(&config.object)?,
        space,
    ))
}

/// Settings of the data generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// (x0, x_g) pairs.
    pub pairs: usize,
    /// Episodes per pair (n), hidden parameters redrawn for each.
    pub episodes_per_pair: usize,
    /// Range the cup's x is redrawn from (world frame, m); `None` keeps the scenario's.
    pub cup_x: Option<[f64; 2]>,
    /// Range the cup's y is redrawn from; `None` keeps the scenario's.
    pub cup_y: Option<[f64; 2]>,
    /// Free distance kept between the cup's and the bar's footprint circles when the cup is
    /// redrawn, m: room for the largest cup the hidden-parameter redraw can make.
    pub clearance: f64,
    /// Pairs between flushes of the dataset.
    pub flush_every: usize,
    /// Seed of the pairs and episodes.
    pub seed: u64,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            pairs: 2_000,
            episodes_per_pair: 5,
            // The skill's domain, cups beyond reach (the policy's x from 0.75), out to the low
            // table's far edge less the largest cup: Θ sees the cups the bar cannot get
            // behind as well as easy ones. Not nearer cups: Pick takes them without Retrieve,
            // and the policy, never trained there, fails them at random (success 0.31 to 0.77
            // over [0.5, 0.75)), which no function of x0 can learn.
            cup_x: Some([0.75, 1.2]),
            cup_y: Some([-0.2, 0.2]),
            clearance: 0.03,
            flush_every: 100,
            seed: 0,
        }
    }
}

impl DataConfig {
    /// Refuses values no generation can use, naming the field.
    pub fn validate(&self) -> Result<(), TrainError> {
        if self.pairs == 0 {
            return Err(TrainError::config("data.pairs", 0, "must be at least 1"));
        }
        if self.episodes_per_pair == 0 {
            return Err(TrainError::config(
                "data.episodes_per_pair",
                0,
                "must be at least 1",
            ));
        }
        if self.flush_every == 0 {
            return Err(TrainError::config(
                "data.flush_every",
                0,
                "must be at least 1",
            ));
        }
        validate_range("data.cup_x", self.cup_x)?;
        validate_range("data.cup_y", self.cup_y)?;
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(TrainError::config(
                "data.clearance",
                self.clearance,
                "must be finite and >= 0",
            ));
        }
        Ok(())
    }
}

/// Seed of pair `pair`'s scene and goal.
pub fn pair_seed(seed: u64, pair: usize) -> u64 {
    orl_skill_envs::episode_seed(seed, 0, pair as u64)
}

/// Seed of the hidden parameters of episode `episode` of pair `pair`.
pub fn hidden_seed(seed: u64, pair: usize, episode: usize) -> u64 {
    orl_skill_envs::episode_seed(seed, 1 + episode, pair as u64)
}

/// Refuses an optional `[low, high]` range that is not finite and ordered, naming `field`.
pub(crate) fn validate_range(
    field: &'static str,
    range: Option<[f64; 2]>,
) -> Result<(), TrainError> {
    match range {
        Some([lo, hi]) if !(lo.is_finite() && hi.is_finite() && lo <= hi) => {
            Err(TrainError::config(
                field,
                format!("[{lo}, {hi}]"),
                "must be [low, high] with low <= high",
            ))
        }
        _ => Ok(()),
    }
}

/// ChaCha streams of a pair seed (the scenario draws from stream 0).
const GOAL_STREAM: u64 = 1;
const CUP_STREAM: u64 = 2;

/// Moves `name` to `xy` and `yaw` on its table (resting on the top).
pub(crate) fn place(
    scene: &mut SceneInstance,
    name: &str,
    xy: [f64; 2],
    yaw: f64,
) -> Result<(), TrainError> {
    let top = scene
        .object(name)
        .and_then(|o| scene.table(&o.support))
        .map(orl_scenario::Table::top_z)
        .ok_or_else(|| TrainError::Data(format!("no object `{name}` on a table")))?;
    let o = scene
        .objects
        .iter_mut()
        .find(|o| o.name == name)
        .expect("found above");
    o.pose = Isometry3::from_parts(
        Translation3::new(xy[0], xy[1], top + o.shape.half_height()),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    );
    Ok(())
}

/// One (x0, x_g) pair as drawn: the scene and the goal.
#[derive(Debug, Clone)]
pub struct DrawnPair {
    /// The scene of x0 (its hidden parameters are those of the pair seed).
    pub scene: SceneInstance,
    /// x_g.
    pub goal: [f64; 2],
}

/// Draws pair `pair`: a scene of the scenario, the cup redrawn from the data ranges, a goal.
pub fn draw_pair(
    scenario: &Scenario,
    env: &RetrieveEnv,
    data: &DataConfig,
    pair: usize,
) -> Result<DrawnPair, TrainError> {
    let seed = pair_seed(data.seed, pair);
    let mut scene = scenario
        .instantiate(seed)
        .map_err(orl_skill_envs::EnvError::from)?;
    let config = env.config();
    if data.cup_x.is_some() || data.cup_y.is_some() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(CUP_STREAM);
        let cup = scene
            .object(&config.object)
            .ok_or_else(|| TrainError::Data(format!("no object `{}`", config.object)))?
            .clone();
        let bar = scene
            .object(&config.tool)
            .ok_or_else(|| TrainError::Data(format!("no object `{}`", config.tool)))?
            .clone();
        let table = scene
            .table(&cup.support)
            .ok_or_else(|| TrainError::Data(format!("no table `{}`", cup.support)))?
            .clone();
        let draw = |rng: &mut ChaCha8Rng, range: Option<[f64; 2]>, now: f64| match range {
            Some([lo, hi]) if hi > lo => rng.random_range(lo..hi),
            Some([lo, _]) => lo,
            None => now,
        };
        let r_cup = cup.shape.footprint_radius();
        let keep = bar.shape.footprint_radius() + r_cup + data.clearance;
        let bar_xy = bar.pose.translation.vector.xy();
        let mut placed = false;
        for _ in 0..1_000 {
            let x = draw(&mut rng, data.cup_x, cup.pose.translation.x);
            let y = draw(&mut rng, data.cup_y, cup.pose.translation.y);
            if table.covers_xy(x, y, r_cup)
                && (nalgebra::Vector2::new(x, y) - bar_xy).norm() >= keep
            {
                place(&mut scene, &config.object, [x, y], yaw_of(&cup.pose))?;
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(TrainError::config(
                "data.cup_x/cup_y",
                format!("{:?} x {:?}", data.cup_x, data.cup_y),
                &format!(
                    "pair {pair}: no cup position on `{}` clear of the bar in 1000 draws",
                    table.name
                ),
            ));
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(GOAL_STREAM);
    let goal = env.draw_goal(&scene, &mut rng)?;
    Ok(DrawnPair { scene, goal })
}

/// `x0`'s poses in a scene whose hidden parameters (sizes, masses, frictions) come from
/// `hidden_seed`.
pub fn with_hidden_parameters(
    scenario: &Scenario,
    x0: &SceneInstance,
    config: &RetrieveConfig,
    hidden_seed: u64,
) -> Result<SceneInstance, TrainError> {
    let mut scene = scenario
        .instantiate(hidden_seed)
        .map_err(orl_skill_envs::EnvError::from)?;
    for name in [&config.tool, &config.object] {
        let pose = x0
            .object(name)
            .ok_or_else(|| TrainError::Data(format!("no object `{name}` in x0")))?
            .pose;
        let t = pose.translation;
        place(&mut scene, name, [t.x, t.y], yaw_of(&pose))?;
    }
    Ok(scene)
}

/// One pair's records.
#[derive(Debug, Clone, PartialEq)]
pub struct PairRecords {
    /// x0.
    pub initial_state: Vec<f64>,
    /// x_g.
    pub goal: [f64; 2],
    /// x̂_g of each episode.
    pub effects: Vec<Vec<f64>>,
    /// s of each episode.
    pub success: Vec<bool>,
}

/// Runs the episodes of pair `pair`.
pub fn generate_pair<A: Actor>(
    scenario: &Scenario,
    env: &mut RetrieveEnv,
    actor: &mut A,
    data: &DataConfig,
    pair: usize,
) -> Result<PairRecords, TrainError> {
    let space = retrieve_state_space(env);
    let drawn = draw_pair(scenario, env, data, pair)?;
    let config = env.config().clone();
    let initial_state = scene_state(&drawn.scene, &config, &space)?;
    let mut effects = Vec::with_capacity(data.episodes_per_pair);
    let mut success = Vec::with_capacity(data.episodes_per_pair);
    for j in 0..data.episodes_per_pair {
        let scene = with_hidden_parameters(
            scenario,
            &drawn.scene,
            &config,
            hidden_seed(data.seed, pair, j),
        )?;
        let first = env.reset_to(scene, drawn.goal)?;
        let result = run_episode(env, actor, first)?;
        let bar = result
            .effect
            .tool
            .ok_or_else(|| TrainError::Data("Retrieve's effect state has no bar pose".into()))?;
        effects.push(retrieve_state(&bar, &result.effect.object, &space));
        success.push(result.success);
    }
    Ok(PairRecords {
        initial_state,
        goal: drawn.goal,
        effects,
        success,
    })
}

/// Writes (or continues) the dataset in `dir`: pairs `already..data.pairs`, `workers`
/// threads, `make` building one environment and actor per worker, flushed every
/// `data.flush_every` pairs. An existing dataset of another shape is an error.
pub fn generate_dataset<A, M>(
    scenario: &Scenario,
    data: &DataConfig,
    dir: &Path,
    workers: usize,
    make: M,
) -> Result<SubGoalDataset, TrainError>
where
    A: Actor,
    M: Fn() -> Result<(RetrieveEnv, A), TrainError> + Sync,
{
    data.validate()?;
    let shape = DatasetShape {
        state_dim: RETRIEVE_STATE_DIM,
        goal_dim: RETRIEVE_GOAL_DIM,
        effects_per_pair: data.episodes_per_pair,
    };
    write_pairs(
        dir,
        shape,
        data.pairs,
        data.flush_every,
        workers,
        make,
        |(env, actor), i| generate_pair(scenario, env, actor, data, i),
    )
}

/// The dataset writer of every skill: pairs `already..pairs` of `dir` (created, or continued
/// when it holds a dataset of `shape`), `job(worker state, pair)` run on `workers` threads
/// with one state per worker made by `make`, flushed every `flush_every` pairs. Each pair
/// depends on its index alone, so the dataset is the same for any number of workers.
pub fn write_pairs<S, M, J>(
    dir: &Path,
    shape: DatasetShape,
    pairs: usize,
    flush_every: usize,
    workers: usize,
    make: M,
    job: J,
) -> Result<SubGoalDataset, TrainError>
where
    M: Fn() -> Result<S, TrainError> + Sync,
    J: Fn(&mut S, usize) -> Result<PairRecords, TrainError> + Sync,
{
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let mut writer = if dir.join("format.toml").is_file() {
        let w = DatasetWriter::append_to(dir).map_err(skill_error)?;
        let existing = SubGoalDataset::read(dir).map_err(skill_error)?.shape();
        if existing != shape {
            return Err(TrainError::format(
                dir.join("format.toml"),
                format!("holds a dataset of {existing:?}, the recipe asks for {shape:?}"),
            ));
        }
        w
    } else {
        DatasetWriter::create(dir, shape).map_err(skill_error)?
    };
    let start = writer.pairs();
    if start > pairs {
        return Err(TrainError::format(
            dir.join("format.toml"),
            format!("{start} pairs, more than the {pairs} asked for"),
        ));
    }
    let mut next = start;
    while next < pairs {
        let end = (next + flush_every.max(1)).min(pairs);
        let chunk = parallel_jobs(
            end - next,
            workers,
            &format!("data {next}..{end}/{pairs}"),
            "pairs",
            &make,
            |state, k| job(state, next + k),
        )?;
        for p in &chunk {
            let outcomes: Vec<EpisodeOutcome> = p
                .effects
                .iter()
                .zip(&p.success)
                .map(|(e, &s)| EpisodeOutcome {
                    effect_state: e,
                    success: s,
                })
                .collect();
            writer
                .append(&p.initial_state, &p.goal, &outcomes)
                .map_err(skill_error)?;
        }
        writer.flush().map_err(skill_error)?;
        next = end;
    }
    writer.finish().map_err(skill_error)
}

/// The discriminator's training set of a dataset: one example per episode, input x0,
/// label s (the paper's Θ: "does the skill succeed from this state").
pub fn labelled_initial_states(data: &SubGoalDataset) -> crate::LabelledSet {
    let shape = data.shape();
    let mut inputs = Vec::with_capacity(data.records() * shape.state_dim);
    let mut labels = Vec::with_capacity(data.records());
    for i in 0..data.pairs() {
        for j in 0..shape.effects_per_pair {
            inputs.extend(data.initial_state(i).iter().map(|&v| v as f32));
            labels.push(data.success(i, j));
        }
    }
    crate::LabelledSet {
        inputs,
        labels,
        input_len: shape.state_dim,
    }
}
