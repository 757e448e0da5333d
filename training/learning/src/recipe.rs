//! The whole recipe of a skill bundle, from SAC to `models/retrieve/`:
//!
//! train (SAC, resumable run folder) -> export `policy.onnx` -> evaluate (kinematic N, arm M)
//! -> generate the dataset -> train Θ -> heatmap -> write and open the bundle -> measure σ's
//! optimism against execution -> `report.json` / `report.md`.
//!
//! Every stage is skipped when its output exists (a lab reruns only data generation with
//! `force = [Stage::Data]`); forcing a stage also redoes every stage after it that depends on
//! it. The recipe is TOML ([`RetrieveRecipe`]): every table and field has a default, and an
//! unknown key is an error that names it.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use orl_skill_envs::{Env, ExecutionMode, RetrieveConfig, RetrieveEnv};
use orl_skills::SubGoalDataset;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};

use crate::bundle_writer::{
    BundleSpec, RETRIEVE_ARGUMENTS, RETRIEVE_OPERATOR, RETRIEVE_PLANNING, write_bundle,
};
use crate::datagen::{DataConfig, generate_dataset, retrieve_goal_space, retrieve_state_space};
use crate::evaluate::{EvaluationReport, OnnxActor, skill_error};
use crate::export::ExportNames;
use crate::heatmap::{Footprint, Grid, MapOverlay, plot_heatmap};
use crate::optimism::{OptimismConfig, OptimismReport, measure_optimism};
use crate::recipe_stages::{
    PpoSummary, Stages, dataset_stage, evaluate_modes, optimism_stage, ppo_markdown, ppo_stage,
    theta_stage, train_and_export, vec_envs, write_reports,
};
use crate::select::{Selection, SelectionConfig, select_checkpoint};
use crate::theta::{ThetaReport, train_theta};
use crate::{
    DiscriminatorConfig, PpoConfig, RunDir, Sac, SacConfig, TrainError, export_policy_onnx,
};

/// Evaluation sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluationConfig {
    /// Episodes in the kinematic (training) mode.
    pub episodes: usize,
    /// Episodes with the simulated arm (0 skips it).
    pub arm_episodes: usize,
    /// Episodes in the kinematic mode that refuses what the arm could not reach
    /// (`ExecutionMode::KinematicInReach`; 0 skips it).
    pub in_reach_episodes: usize,
    /// Base of the evaluation seeds.
    pub seed: u64,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self {
            episodes: 1_000,
            arm_episodes: 100,
            in_reach_episodes: 300,
            seed: 0,
        }
    }
}

/// The heatmap's grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeatmapConfig {
    /// Cells along x and y over the table top.
    pub cells: [usize; 2],
}

impl Default for HeatmapConfig {
    fn default() -> Self {
        Self { cells: [100, 50] }
    }
}

/// Everything that makes the Retrieve bundle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RetrieveRecipe {
    /// The scenario file (relative to the working folder).
    pub scenario: PathBuf,
    /// Worker threads of evaluation, data generation and the optimism check (0: all cores).
    pub workers: usize,
    /// Environments SAC steps in parallel.
    pub training_envs: usize,
    /// SAC.
    pub sac: SacConfig,
    /// Which checkpoint becomes the policy.
    pub selection: SelectionConfig,
    /// The environment; fields left out keep `RetrieveConfig::default()`'s values.
    #[serde(deserialize_with = "over_defaults")]
    pub env: RetrieveConfig,
    /// Evaluation.
    pub evaluation: EvaluationConfig,
    /// Data generation.
    pub data: DataConfig,
    /// Θ's training.
    pub discriminator: DiscriminatorConfig,
    /// The heatmap.
    pub heatmap: HeatmapConfig,
    /// σ's optimism against execution.
    pub optimism: OptimismConfig,
    /// PPO beside SAC for the learning curves (SB3's defaults, SAC's steps).
    pub ppo: PpoConfig,
}

impl Default for RetrieveRecipe {
    fn default() -> Self {
        Self {
            scenario: PathBuf::from("scenarios/retrieve-released.toml"),
            workers: 0,
            training_envs: 2,
            // 6,000 demonstrated steps seed the buffer and are cloned; hindsight goals
            // (4 a transition) relabel every episode (docs/skills.md, "Training").
            // 24,000 steps scored every 2,000 from 8,000: the run's success wanders by
            // +-0.05 between checkpoints after cloning (docs/figures.md, "Retrieve learner
            // variants"), so the selection looks at many and on 400 episodes.
            sac: SacConfig {
                total_steps: 24_000,
                batch_size: 256,
                hindsight_goals: 4,
                learning_starts: 6_000,
                demonstration_steps: 6_000,
                demonstration_noise: 0.02,
                demonstration_bc_weight: 50.0,
                initial_updates: 6_000,
                checkpoint_every: 2_000,
                ..SacConfig::default()
            },
            selection: SelectionConfig {
                episodes: 400,
                from_steps: 8_000,
                ..SelectionConfig::default()
            },
            env: RetrieveConfig::default(),
            evaluation: EvaluationConfig::default(),
            data: DataConfig::default(),
            discriminator: DiscriminatorConfig::default(),
            heatmap: HeatmapConfig::default(),
            optimism: OptimismConfig::default(),
            ppo: PpoConfig {
                total_steps: 24_000,
                checkpoint_every: 24_000,
                ..PpoConfig::default()
            },
        }
    }
}

/// Merges a partial TOML table over the serialised defaults. With `strict`, keys the
/// defaults do not have are refused (`RetrieveConfig` has no serde defaults and no
/// `deny_unknown_fields`); otherwise they are added, for the typed deserialisation (which
/// denies unknown fields) to judge: `None` defaults are absent from the serialised table.
pub(crate) fn merge(
    base: &mut toml::Value,
    over: toml::Value,
    at: &str,
    strict: bool,
) -> Result<(), String> {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                let here = format!("{at}.{k}");
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v, &here, strict)?,
                    None if !strict => {
                        b.insert(k, v);
                    }
                    None => {
                        let known: Vec<&String> = b.keys().collect();
                        return Err(format!("unknown field `{here}`, expected one of {known:?}"));
                    }
                }
            }
            Ok(())
        }
        (slot, v) => {
            *slot = v;
            Ok(())
        }
    }
}

pub(crate) fn over_defaults<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: Deserializer<'de>,
    T: Serialize + DeserializeOwned + Default,
{
    let over = toml::Value::deserialize(d)?;
    let mut base = toml::Value::try_from(T::default()).map_err(serde::de::Error::custom)?;
    merge(&mut base, over, "env", true).map_err(serde::de::Error::custom)?;
    base.try_into().map_err(serde::de::Error::custom)
}

impl RetrieveRecipe {
    /// Reads a recipe file.
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses recipe `text` as read from `path`; tables and fields left out keep the
    /// values of [`RetrieveRecipe::default`] (not those of each table's own default).
    pub fn parse(text: &str, path: &Path) -> Result<Self, TrainError> {
        let bad = |e: String| TrainError::format(path, e);
        let over: toml::Value = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut base = toml::Value::try_from(Self::default()).map_err(|e| bad(e.to_string()))?;
        merge(&mut base, over, "recipe", false).map_err(bad)?;
        let recipe: Self = base
            .try_into()
            .map_err(|e: toml::de::Error| bad(e.to_string()))?;
        recipe.validate()?;
        Ok(recipe)
    }

    /// Sets every stage's seed to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.sac.seed = seed;
        self.ppo.seed = seed;
        self.evaluation.seed = seed;
        // Selection scores episodes of its own: never the final evaluation's.
        self.selection.seed = seed.wrapping_add(1);
        self.data.seed = seed;
        self.discriminator.seed = seed;
        self.optimism.seed = seed;
        self
    }

    /// Refuses values no run can use, naming the field.
    pub fn validate(&self) -> Result<(), TrainError> {
        self.sac.validate()?;
        self.data.validate()?;
        if self.training_envs == 0 {
            return Err(TrainError::config("training_envs", 0, "must be at least 1"));
        }
        if self.optimism.k == 0 {
            return Err(TrainError::config("optimism.k", 0, "must be at least 1"));
        }
        let shared = self.episodes_shared_by_selection_and_evaluation();
        if shared > 0 {
            return Err(TrainError::config(
                "selection.seed",
                self.selection.seed,
                &format!(
                    "draws {shared} of the episodes that evaluation.seed = {} scores: a \
                     checkpoint would be scored on the episodes it was selected on",
                    self.evaluation.seed
                ),
            ));
        }
        Ok(())
    }

    /// Episodes that checkpoint selection and the final (kinematic) evaluation have in
    /// common, computed from both seed lists; `validate` refuses any.
    pub fn episodes_shared_by_selection_and_evaluation(&self) -> usize {
        crate::evaluate::shared_episodes(
            self.selection.seed,
            self.selection.episodes,
            self.evaluation.seed,
            self.evaluation.episodes,
        )
    }
}

/// A stage of the recipe, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// SAC.
    Train,
    /// `policy.onnx`.
    Export,
    /// `evaluation.json`.
    Evaluate,
    /// `dataset/`.
    Data,
    /// `discriminator.onnx`, `theta.json`, `discriminator_loss.png`.
    Discriminator,
    /// `heatmap.png`.
    Heatmap,
    /// `optimism.json`.
    Optimism,
    /// `ppo.json`, `curve_ppo.csv` and `curve.png` redrawn with SAC beside PPO.
    Ppo,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 8] = [
        Stage::Train,
        Stage::Export,
        Stage::Evaluate,
        Stage::Data,
        Stage::Discriminator,
        Stage::Heatmap,
        Stage::Optimism,
        Stage::Ppo,
    ];

    /// The stages whose outputs this one reads.
    fn inputs(self) -> &'static [Stage] {
        match self {
            Stage::Train => &[],
            Stage::Export => &[Stage::Train],
            Stage::Evaluate | Stage::Data => &[Stage::Export],
            Stage::Discriminator => &[Stage::Data],
            Stage::Heatmap => &[Stage::Discriminator],
            Stage::Optimism => &[Stage::Export, Stage::Data],
            Stage::Ppo => &[Stage::Train],
        }
    }
}

impl FromStr for Stage {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "train" => Stage::Train,
            "export" => Stage::Export,
            "evaluate" => Stage::Evaluate,
            "data" => Stage::Data,
            "discriminator" => Stage::Discriminator,
            "heatmap" => Stage::Heatmap,
            "optimism" => Stage::Optimism,
            "ppo" => Stage::Ppo,
            other => {
                return Err(format!(
                    "unknown stage `{other}`: train, export, evaluate, data, discriminator, heatmap, optimism, ppo"
                ));
            }
        })
    }
}

/// The stages `force` redoes, with everything downstream of them.
pub fn forced_closure(force: &[Stage]) -> Vec<Stage> {
    let mut out: Vec<Stage> = Vec::new();
    for s in Stage::ALL {
        if force.contains(&s) || s.inputs().iter().any(|i| out.contains(i)) {
            out.push(s);
        }
    }
    out
}

/// The training run's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Environment steps of the run.
    pub steps: u64,
    /// Episodes of the learning curve.
    pub episodes: usize,
    /// Success rate of the last 100 training episodes (exploration noise on).
    pub last_100_success_rate: f64,
    /// The checkpoints scored and the one exported; `None`: the last one, unscored.
    #[serde(default)]
    pub selection: Option<Selection>,
}

/// The dataset's summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Pairs.
    pub pairs: usize,
    /// Episodes per pair.
    pub episodes_per_pair: usize,
    /// Records.
    pub records: usize,
    /// Share of successful episodes.
    pub success_rate: f64,
    /// Pairs with at least one success (σ can substitute them).
    pub pairs_with_success: usize,
}

impl DatasetSummary {
    /// Counts `data`.
    pub fn of(data: &SubGoalDataset) -> Self {
        let n = data.shape().effects_per_pair;
        let successes: usize = (0..data.pairs())
            .map(|i| (0..n).filter(|&j| data.success(i, j)).count())
            .sum();
        Self {
            pairs: data.pairs(),
            episodes_per_pair: n,
            records: data.records(),
            success_rate: successes as f64 / data.records().max(1) as f64,
            pairs_with_success: (0..data.pairs())
                .filter(|&i| (0..n).any(|j| data.success(i, j)))
                .count(),
        }
    }
}

/// Every measured figure of a recipe run (`report.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecipeReport {
    /// The recipe.
    pub recipe: RetrieveRecipe,
    /// The training run, when it was (re)loaded in this process.
    pub training: Option<TrainingSummary>,
    /// Kinematic evaluation.
    pub evaluation: EvaluationReport,
    /// Arm evaluation, if run.
    pub arm_evaluation: Option<EvaluationReport>,
    /// Evaluation within the arm's reach, if run.
    #[serde(default)]
    pub in_reach_evaluation: Option<EvaluationReport>,
    /// The dataset.
    pub dataset: DatasetSummary,
    /// Θ.
    pub theta: ThetaReport,
    /// σ's optimism against execution.
    pub optimism: OptimismReport,
    /// PPO's run beside SAC's.
    #[serde(default)]
    pub ppo: Option<PpoSummary>,
}

/// Where a recipe writes.
#[derive(Debug, Clone, PartialEq)]
pub struct RecipeOptions {
    /// The bundle folder (e.g. `models/retrieve`).
    pub out: PathBuf,
    /// The SAC run folder (checkpoints, replay buffer; not part of the bundle).
    pub run_dir: PathBuf,
    /// Stages to redo although their outputs exist.
    pub force: Vec<Stage>,
}

pub(crate) fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| TrainError::format(path, e.to_string()))
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| TrainError::format(path, e.to_string()))?;
    crate::run::write_atomically(path, text.as_bytes())
}

pub(crate) fn log(message: impl AsRef<str>) {
    eprintln!("[recipe] {}", message.as_ref());
}

/// Runs the Retrieve recipe into `options.out`.
pub fn run_retrieve(
    recipe: &RetrieveRecipe,
    options: &RecipeOptions,
) -> Result<RecipeReport, TrainError> {
    recipe.validate()?;
    let out = &options.out;
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let mut stages = Stages::new(&options.force);
    let scenario =
        orl_scenario::Scenario::load(&recipe.scenario).map_err(orl_skill_envs::EnvError::from)?;
    let env_config = recipe.env.clone();
    let probe = RetrieveEnv::new(scenario.clone(), env_config.clone())?;
    let observation = probe.observation_space().clone();
    let action = probe.action_space().clone();
    let state_space = retrieve_state_space(&probe);
    let goal_space = retrieve_goal_space(&probe);
    write_json(&out.join("recipe.json"), recipe)?;

    let policy = out.join("policy.onnx");
    let training = train_and_export(
        &mut stages,
        options,
        &policy,
        &recipe.sac,
        vec_envs(recipe.training_envs, || {
            RetrieveEnv::new(scenario.clone(), env_config.clone())
        }),
        |run, last| {
            let (sac, selection) = select_policy(recipe, &scenario, run, last)?;
            export_policy_onnx(
                sac.actor(),
                observation.len(),
                &ExportNames::policy(),
                &policy,
            )?;
            Ok(selection)
        },
    )?;

    let make = |mode: ExecutionMode| {
        let scenario = scenario.clone();
        let config = RetrieveConfig {
            mode,
            ..env_config.clone()
        };
        let (policy, observation, action) = (policy.clone(), observation.clone(), action.clone());
        move || {
            Ok((
                RetrieveEnv::new(scenario.clone(), config.clone())?,
                OnnxActor::load(&policy, &observation, &action)?,
            ))
        }
    };
    let (evaluation, arm_evaluation, in_reach_evaluation) =
        evaluate_modes(&stages, out, &recipe.evaluation, recipe.workers, make)?;
    let dataset = dataset_stage(&mut stages, out, recipe.data.pairs, |dir| {
        generate_dataset(
            &scenario,
            &recipe.data,
            dir,
            recipe.workers,
            make(env_config.mode),
        )
    })?;
    let theta = theta_stage(&mut stages, out, |loss_png| {
        train_theta(&dataset, &state_space, &recipe.discriminator, loss_png)
    })?;

    // The bundle (cheap; always rewritten so that it matches the files).
    let spec = BundleSpec {
        name: "retrieve".into(),
        arguments: RETRIEVE_ARGUMENTS.map(String::from).to_vec(),
        operator: RETRIEVE_OPERATOR.into(),
        epsilon: env_config.goal_tolerance,
        k: recipe.optimism.k,
        state: state_space.clone(),
        goal: goal_space,
        observation: observation.clone(),
        action: action.clone(),
        threshold: f64::from(recipe.discriminator.threshold),
        discriminator_input: orl_skills::DiscriminatorInput::State,
        planning: Some(format!(
            "{RETRIEVE_PLANNING}\n{}",
            crate::bundle_writer::target_size_line(&scenario, &env_config.object)?
        )),
        // The stack carries out the sweep (the slides lie beyond the arm's reach).
        motion: (env_config.action == orl_skill_envs::RetrieveAction::Sweep).then(|| {
            crate::bundle_writer::sweep_motion_table(
                &env_config.sweep,
                &env_config.speed,
                env_config.max_steps,
            )
        }),
    };
    let mut bundle = write_bundle(out, &spec)?;
    log(format!("bundle {} opens", out.display()));

    let heatmap_png = out.join("heatmap.png");
    if stages.needs(Stage::Heatmap, &[&heatmap_png]) {
        retrieve_heatmap(
            &scenario.nominal(),
            &env_config,
            &mut bundle.discriminator,
            recipe.heatmap.cells,
            recipe.data.cup_x.zip(recipe.data.cup_y),
            &heatmap_png,
        )?;
    }

    let optimism = optimism_stage(
        &stages,
        out,
        &dataset,
        &bundle.manifest.spaces.state,
        |generator| {
            measure_optimism(
                &scenario,
                generator,
                &recipe.optimism,
                &env_config,
                recipe.workers,
                make(env_config.mode),
            )
        },
    )?;

    let ppo = ppo_stage(
        &mut stages,
        options,
        &recipe.ppo,
        vec_envs(recipe.training_envs, || {
            RetrieveEnv::new(scenario.clone(), env_config.clone())
        }),
    )?;

    let report = RecipeReport {
        recipe: recipe.clone(),
        training,
        evaluation,
        arm_evaluation,
        in_reach_evaluation,
        dataset: DatasetSummary::of(&dataset),
        theta,
        optimism,
        ppo: Some(ppo),
    };
    write_reports(out, &report, &report_markdown(&report))?;
    Ok(report)
}

/// The learner to export: when `recipe.selection` scores episodes, the best of `run`'s
/// checkpoints (SAC's actor can drift past its best late in the run), else `last`. The
/// checkpoints are scored in the mode the run trained in (the arm's is too slow to score
/// with: kinematic then).
fn select_policy(
    recipe: &RetrieveRecipe,
    scenario: &orl_scenario::Scenario,
    run: &RunDir,
    last: Sac,
) -> Result<(Sac, Option<Selection>), TrainError> {
    if recipe.selection.episodes == 0 {
        return Ok((last, None));
    }
    let mode = match recipe.env.mode {
        ExecutionMode::Arm => ExecutionMode::Kinematic,
        trained => trained,
    };
    let config = RetrieveConfig {
        mode,
        ..recipe.env.clone()
    };
    let (sac, selection) = select_checkpoint(
        run,
        &recipe.sac,
        &recipe.selection,
        recipe.workers,
        mode,
        || Ok(RetrieveEnv::new(scenario.clone(), config.clone())?),
    )?;
    log(format!(
        "selected the checkpoint at {} steps",
        selection.selected_steps
    ));
    Ok((sac, Some(selection)))
}

/// Θ over the top of the cup's table: the bar at its nominal pose, both yaws 0; `data_cups`
/// (the x and y ranges the dataset's cups were drawn from) is outlined.
pub fn retrieve_heatmap(
    nominal: &orl_scenario::SceneInstance,
    config: &RetrieveConfig,
    discriminator: &mut orl_skills::Discriminator,
    cells: [usize; 2],
    data_cups: Option<([f64; 2], [f64; 2])>,
    out: &Path,
) -> Result<(), TrainError> {
    let missing = |what: &str| TrainError::Data(format!("nominal scene: no {what}"));
    let cup = nominal
        .object(&config.object)
        .ok_or_else(|| missing("cup"))?;
    let bar = nominal.object(&config.tool).ok_or_else(|| missing("bar"))?;
    let table = nominal
        .table(&cup.support)
        .ok_or_else(|| missing("table"))?;
    let (c, h) = (table.pose.translation.vector, table.half_extents);
    let b = bar.pose.translation.vector;
    let grid = Grid::sample(
        [c.x - h.x, c.x + h.x],
        [c.y - h.y, c.y + h.y],
        cells[0],
        cells[1],
        |points| {
            let inputs: Vec<f32> = points
                .iter()
                .flat_map(|p| [b.x as f32, b.y as f32, 0.0, p[0] as f32, p[1] as f32, 0.0])
                .collect();
            Ok(discriminator
                .success_probabilities(&inputs)
                .map_err(skill_error)?
                .into_iter()
                .map(f64::from)
                .collect())
        },
    )?;
    let footprint = |pose: &nalgebra::Isometry3<f64>, half: [f64; 2]| Footprint {
        centre: [pose.translation.x, pose.translation.y],
        half_extents: half,
        yaw: pose.rotation.euler_angles().2,
    };
    let bar_half = match bar.shape {
        orl_scenario::Shape::Cuboid { half_extents } => [half_extents.x, half_extents.y],
        orl_scenario::Shape::Cylinder { radius, .. } => [radius, radius],
    };
    let base = nominal.robot.base.translation.vector;
    let overlay = MapOverlay {
        title: format!(
            "Θ_Retrieve: P(success) of the cup's position (bar at [{:.2}, {:.2}])",
            b.x, b.y
        ),
        tables: nominal
            .tables
            .iter()
            .map(|t| footprint(&t.pose, [t.half_extents.x, t.half_extents.y]))
            .collect(),
        objects: vec![footprint(&bar.pose, bar_half)],
        robot_base: Some([base.x, base.y]),
        rings: config.goal_radius.to_vec(),
        data_region: data_cups.map(|([x0, x1], [y0, y1])| {
            (
                Footprint {
                    centre: [0.5 * (x0 + x1), 0.5 * (y0 + y1)],
                    half_extents: [0.5 * (x1 - x0), 0.5 * (y1 - y0)],
                    yaw: 0.0,
                },
                "cups of Θ's data".to_string(),
            )
        }),
    };
    let x = [(base.x - 0.1).min(c.x - h.x - 0.05), c.x + h.x + 0.05];
    let y = [c.y - h.y - 0.15, c.y + h.y + 0.15];
    plot_heatmap(&grid, 0.5, &overlay, x, y, out)
}

pub(crate) fn pct(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

pub(crate) fn opt(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |v| format!("{v:.3}"))
}

fn eval_row(e: &EvaluationReport) -> String {
    format!(
        "| {:?} | {} | {} [{}, {}] | {} | {} | {:.2} | {:.2} |\n",
        e.mode,
        e.episodes,
        pct(e.success_rate),
        pct(e.success_wilson95[0]),
        pct(e.success_wilson95[1]),
        pct(e.off_table_rate),
        e.execution_failures,
        e.mean_steps,
        e.mean_return
    )
}

/// The evaluation table of a bundle's report (the mode it trained in, then the arm's and the
/// in-reach mode's where run) and their failures by cause, one line each.
pub(crate) fn evaluations_markdown(
    evaluation: &EvaluationReport,
    arm: Option<&EvaluationReport>,
    in_reach: Option<&EvaluationReport>,
) -> String {
    let all: Vec<&EvaluationReport> = [Some(evaluation), arm, in_reach]
        .into_iter()
        .flatten()
        .collect();
    let mut s = String::from(
        "| mode | episodes | success [Wilson 95 %] | off table | execution failures | mean steps | mean return |\n|---|---|---|---|---|---|---|\n",
    );
    for e in &all {
        s += &eval_row(e);
    }
    s += "\nFailures by cause:\n\n";
    for e in &all {
        s += &format!("- {:?}: {}\n", e.mode, e.failures.summary());
    }
    s + "\n"
}

/// `report.md` of a report.
pub fn report_markdown(r: &RecipeReport) -> String {
    let mut s = String::from("# Retrieve bundle report\n\n");
    if let Some(t) = &r.training {
        s += &format!(
            "## Training\n\nSAC, {} environment steps, {} episodes; success of the last 100 training episodes {}.\n\n![learning curve](curve.png)\n\n",
            t.steps,
            t.episodes,
            pct(t.last_100_success_rate)
        );
        if let Some(p) = &r.ppo {
            s += &ppo_markdown(p);
        }
        if let Some(sel) = &t.selection {
            s += &format!(
                "Exported: the checkpoint at {} steps, the best deterministic success over {} episodes in the mode it trained in (seeds of their own):\n\n| steps | success | off table |\n|---|---|---|\n",
                sel.selected_steps, sel.episodes
            );
            for c in &sel.scores {
                s += &format!(
                    "| {} | {} | {} |\n",
                    c.steps,
                    pct(c.success_rate),
                    pct(c.off_table_rate)
                );
            }
            s += "\n";
        }
    }
    s += "## Evaluation (deterministic policy.onnx)\n\n";
    if r.training.as_ref().is_some_and(|t| t.selection.is_some()) {
        s += &format!(
            "Episodes of its own: {} of its {} seeds among the {} checkpoint selection scored (computed from both seed lists); training draws its episodes from another hash stream.\n\n",
            r.recipe.episodes_shared_by_selection_and_evaluation(),
            r.recipe.evaluation.episodes,
            r.recipe.selection.episodes
        );
    }
    s += &evaluations_markdown(
        &r.evaluation,
        r.arm_evaluation.as_ref(),
        r.in_reach_evaluation.as_ref(),
    );
    let d = &r.dataset;
    s += &format!(
        "\n## Dataset\n\n{} pairs x {} episodes = {} records; {} successful; {} pairs with a success.\n\n",
        d.pairs,
        d.episodes_per_pair,
        d.records,
        pct(d.success_rate),
        d.pairs_with_success
    );
    let (t, v) = (&r.theta.train, &r.theta.validation);
    s += &format!(
        "## Θ (MLP 6-32-64-1 on x0, one example per episode)\n\n| split | examples | positive rate | accuracy | balanced accuracy | recall | specificity | majority baseline |\n|---|---|---|---|---|---|---|---|\n| train | {} | {} | {} | {} | {} | {} | {} |\n| validation | {} | {} | {} | {} | {} | {} | {} |\n\nCeiling of any function of the pair on these validation labels (each pair's majority label): {}.\n\n![Θ loss](discriminator_loss.png)\n\n![Θ heatmap](heatmap.png)\n\n",
        t.examples,
        pct(t.positive_rate),
        pct(t.accuracy),
        pct(t.balanced_accuracy),
        pct(t.recall),
        pct(t.specificity),
        pct(t.majority_accuracy),
        v.examples,
        pct(v.positive_rate),
        pct(v.accuracy),
        pct(v.balanced_accuracy),
        pct(v.recall),
        pct(v.specificity),
        pct(v.majority_accuracy),
        r.theta
            .validation_pair_ceiling
            .map_or_else(|| "not recorded".into(), pct)
    );
    let o = &r.optimism;
    s += &format!(
        "## σ: predicted optimism against execution\n\n{} fresh initial states, {} answered, {} rollouts each (hidden parameters redrawn); predicate: a top grasp of the case's cup (its size, whatever a rollout drew) reachable by IK.\n\nmean predicted η {} (neighbourhood share {}), mean measured {}, mean |η - measured| {}, rollout success {}.\n\n| η bin | cases | mean η | mean measured |\n|---|---|---|---|\n",
        o.config.initial_states,
        o.answered,
        o.config.rollouts,
        opt(o.mean_predicted),
        opt(o.mean_expected),
        opt(o.mean_measured),
        opt(o.mean_absolute_error),
        opt(o.mean_success_rate)
    );
    for b in &o.bins {
        s += &format!(
            "| [{:.2}, {:.2}] | {} | {} | {} |\n",
            b.range[0],
            b.range[1],
            b.cases,
            opt(b.mean_predicted),
            opt(b.mean_measured)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_never_scores_the_final_evaluation_episodes() {
        let p = Path::new("retrieve-recipe.toml");
        // The built-in recipe and any --seed keep the two apart.
        for seed in [0, 1, 7] {
            let r = RetrieveRecipe::default().with_seed(seed);
            assert_eq!(
                r.episodes_shared_by_selection_and_evaluation(),
                0,
                "seed {seed}"
            );
            r.validate().unwrap();
        }
        // A recipe file that makes them coincide is refused, naming the field.
        let e = RetrieveRecipe::parse("[selection]\nseed = 0\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("selection.seed") && e.contains("evaluation.seed"),
            "{e}"
        );
        // The count is computed from the seed lists: equal bases share every episode of
        // the shorter list, different ones none.
        assert_eq!(crate::evaluate::shared_episodes(3, 50, 3, 20), 20);
        assert_eq!(crate::evaluate::shared_episodes(3, 50, 4, 50), 0);
    }

    #[test]
    fn recipe_errors_name_the_field() {
        let p = Path::new("retrieve-recipe.toml");
        let e = RetrieveRecipe::parse("[data]\npairz = 3\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("retrieve-recipe.toml") && e.contains("pairz"),
            "{e}"
        );
        let e = RetrieveRecipe::parse("[env]\nmax_step = 3\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("env.max_step"), "{e}");
        let e = RetrieveRecipe::parse("[env.speed]\nlinea = 3.0\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("env.speed.linea"), "{e}");
        let e = RetrieveRecipe::parse("[data]\npairs = 0\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("data.pairs"), "{e}");
        // A partial table keeps the other defaults.
        let r =
            RetrieveRecipe::parse("[env]\nmax_steps = 7\n[sac]\ntotal_steps = 300\n", p).unwrap();
        assert_eq!(r.env.max_steps, 7);
        assert_eq!(
            r.env.goal_tolerance,
            RetrieveConfig::default().goal_tolerance
        );
        assert_eq!(r.sac.total_steps, 300);
        assert_eq!(r.sac.hindsight_goals, 4);
        assert_eq!(
            RetrieveRecipe::parse("", p).unwrap(),
            RetrieveRecipe::default()
        );
    }

    #[test]
    fn forcing_a_stage_redoes_what_depends_on_it() {
        assert_eq!(
            forced_closure(&[Stage::Data]),
            vec![
                Stage::Data,
                Stage::Discriminator,
                Stage::Heatmap,
                Stage::Optimism
            ]
        );
        assert_eq!(forced_closure(&[Stage::Heatmap]), vec![Stage::Heatmap]);
        // PPO's comparison run stands beside SAC's: only a retraining redoes it.
        assert_eq!("ppo".parse::<Stage>(), Ok(Stage::Ppo));
        assert_eq!(forced_closure(&[Stage::Ppo]), vec![Stage::Ppo]);
        assert!(!forced_closure(&[Stage::Export]).contains(&Stage::Ppo));
        assert_eq!(forced_closure(&[Stage::Train]).len(), Stage::ALL.len());
        assert!("dta".parse::<Stage>().unwrap_err().contains("dta"));
    }
}
