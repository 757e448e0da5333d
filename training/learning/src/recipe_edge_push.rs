//! The EdgePush bundle's recipe, to `models/edge-push/`: SAC on the label image (seeded by
//! the scripted demonstrator) -> `policy.onnx` (input `[batch, 1, 48, 64]`) -> evaluation
//! -> the dataset (`crate::edge_push_data`) -> Θ, a CNN on each episode's first image,
//! validated on held-out pairs -> the bundle (Θ's `input_space = "observation"`) -> σ's
//! optimism against execution (an edge grasp reachable by IK) -> `report.json` / `.md`.
//! Stages are skipped when their outputs exist, as in [`crate::recipe`]; there is no
//! heatmap (Θ reads images, not positions).

use std::path::PathBuf;

use orl_skill_envs::{EdgePushConfig, EdgePushEnv, Env, ExecutionMode};
use serde::{Deserialize, Serialize};

use crate::bundle_writer::{
    BundleSpec, EDGE_PUSH_ARGUMENTS, EDGE_PUSH_OPERATOR, EDGE_PUSH_PLANNING, write_bundle,
};
use crate::edge_push_data::{
    EdgePushDataConfig, edge_push_goal_space, edge_push_observation_space, edge_push_state_space,
    generate_edge_push_dataset, labelled_initial_observations, measure_edge_push_optimism,
};
use crate::evaluate::{EvaluationReport, OnnxActor};
use crate::export::{ExportNames, export_image_policy_onnx};
use crate::optimism::{OptimismConfig, OptimismReport};
use crate::recipe::{
    DatasetSummary, EvaluationConfig, RecipeOptions, TrainingSummary, evaluations_markdown, log,
    merge, opt, over_defaults, pct, write_json,
};
use crate::recipe_stages::{
    PpoSummary, Stages, dataset_stage, evaluate_modes, optimism_stage, ppo_markdown, ppo_stage,
    theta_stage, train_and_export, vec_envs, write_reports,
};
use crate::theta::{ThetaReport, train_theta_on};
use crate::{CnnDiscriminator, DiscriminatorConfig, PpoConfig, SacConfig, TrainError};

/// Everything that makes the EdgePush bundle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgePushRecipe {
    /// The scenario file (relative to the working folder).
    pub scenario: PathBuf,
    /// Worker threads of evaluation, data, Θ's images and the optimism check (0: all cores).
    pub workers: usize,
    /// Environments SAC steps in parallel.
    pub training_envs: usize,
    /// SAC.
    pub sac: SacConfig,
    /// The environment (no goal: the released skill); fields left out keep
    /// `EdgePushConfig::default()`'s values.
    #[serde(deserialize_with = "over_defaults")]
    pub env: EdgePushConfig,
    /// Evaluation.
    pub evaluation: EvaluationConfig,
    /// Data generation.
    pub data: EdgePushDataConfig,
    /// Θ's training.
    pub discriminator: DiscriminatorConfig,
    /// σ's optimism against execution.
    pub optimism: OptimismConfig,
    /// PPO beside SAC for the learning curves (SB3's defaults, SAC's steps).
    pub ppo: PpoConfig,
}

impl Default for EdgePushRecipe {
    fn default() -> Self {
        Self {
            scenario: PathBuf::from("scenarios/edge-push.toml"),
            workers: 0,
            training_envs: 2,
            // Demonstrations seed the buffer and are cloned (REFERENCE.md's batch of 200);
            // the actor and critics read the 64 x 48 labels averaged over 4 x 4 blocks.
            sac: SacConfig {
                total_steps: 10_000,
                batch_size: 200,
                demonstration_steps: 2_000,
                demonstration_noise: 0.02,
                demonstration_bc_weight: 50.0,
                initial_updates: 3_000,
                learning_starts: 2_000,
                image_pool: 4,
                checkpoint_every: 5_000,
                ..SacConfig::default()
            },
            env: EdgePushConfig::default(),
            evaluation: EvaluationConfig {
                episodes: 1_000,
                arm_episodes: 50,
                in_reach_episodes: 300,
                seed: 0,
            },
            // The data's scenes hold the serving scene's cup and bar about the plate: the
            // starts the policy (trained without them) fails from are Θ's negatives.
            data: EdgePushDataConfig {
                pairs: 2_000,
                scenario: Some(PathBuf::from("scenarios/edge-push-clutter.toml")),
                ..EdgePushDataConfig::default()
            },
            // Θ's validation loss is lowest near 12 epochs and climbs after (100 epochs:
            // training accuracy 1.0, validation loss 0.24 -> 0.96).
            discriminator: DiscriminatorConfig {
                epochs: 12,
                ..DiscriminatorConfig::default()
            },
            optimism: OptimismConfig::default(),
            ppo: PpoConfig {
                total_steps: 10_000,
                checkpoint_every: 10_000,
                ..PpoConfig::default()
            },
        }
    }
}

impl EdgePushRecipe {
    /// Reads a recipe file.
    pub fn load(path: &std::path::Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parses recipe `text` as read from `path`; what it leaves out keeps
    /// [`EdgePushRecipe::default`]'s values.
    pub fn parse(text: &str, path: &std::path::Path) -> Result<Self, TrainError> {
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
        if self.env.goal.is_some() {
            return Err(TrainError::config(
                "env.goal",
                format!("{:?}", self.env.goal),
                "the EdgePush bundle's policy takes no goal (its sub-goal is implicit)",
            ));
        }
        Ok(())
    }
}

/// Every measured figure of an EdgePush recipe run (`report.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EdgePushReport {
    /// The recipe.
    pub recipe: EdgePushRecipe,
    /// The training run, when it ran in this process.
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

/// Runs the EdgePush recipe into `options.out`.
pub fn run_edge_push(
    recipe: &EdgePushRecipe,
    options: &RecipeOptions,
) -> Result<EdgePushReport, TrainError> {
    recipe.validate()?;
    let out = &options.out;
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    let mut stages = Stages::new(&options.force);
    let scenario =
        orl_scenario::Scenario::load(&recipe.scenario).map_err(orl_skill_envs::EnvError::from)?;
    let env_config = recipe.env.clone();
    let probe = EdgePushEnv::new(scenario.clone(), env_config.clone())?;
    let observation = edge_push_observation_space(&probe)?;
    let action = probe.action_space().clone();
    let state_space = edge_push_state_space(&scenario, &probe)?;
    let goal_space = edge_push_goal_space(&state_space);
    let image = [
        observation.shape[0],
        observation.shape[1],
        observation.shape[2],
    ];
    write_json(&out.join("recipe.json"), recipe)?;

    let policy = out.join("policy.onnx");
    let training = train_and_export(
        &mut stages,
        options,
        &policy,
        &recipe.sac,
        vec_envs(recipe.training_envs, || {
            EdgePushEnv::new(scenario.clone(), env_config.clone())
        }),
        // EdgePush's last checkpoint meets its target; it is exported unscored.
        |_, last| {
            export_image_policy_onnx(last.actor(), image, &ExportNames::policy(), &policy)?;
            Ok(None)
        },
    )?;

    // The data's scenes (and Θ's and σ's) may come from another scenario than training's.
    let data_scenario = match &recipe.data.scenario {
        Some(path) => orl_scenario::Scenario::load(path).map_err(orl_skill_envs::EnvError::from)?,
        None => scenario.clone(),
    };
    let make_env = |scenario: &orl_scenario::Scenario, mode: ExecutionMode| {
        let scenario = scenario.clone();
        let config = EdgePushConfig {
            mode,
            ..env_config.clone()
        };
        move || Ok(EdgePushEnv::new(scenario.clone(), config.clone())?)
    };
    let make = |scenario: &orl_scenario::Scenario, mode: ExecutionMode| {
        let env = make_env(scenario, mode);
        let (policy, observation, action) = (policy.clone(), observation.clone(), action.clone());
        move || Ok((env()?, OnnxActor::load(&policy, &observation, &action)?))
    };
    let (evaluation, arm_evaluation, in_reach_evaluation) =
        evaluate_modes(&stages, out, &recipe.evaluation, recipe.workers, |mode| {
            make(&scenario, mode)
        })?;
    let dataset = dataset_stage(&mut stages, out, recipe.data.pairs, |dir| {
        generate_edge_push_dataset(
            &data_scenario,
            &recipe.data,
            &state_space,
            dir,
            recipe.workers,
            make(&data_scenario, env_config.mode),
        )
    })?;
    let theta = theta_stage(&mut stages, out, |loss_png| {
        let (examples, groups) = labelled_initial_observations(
            &data_scenario,
            &dataset,
            &recipe.data,
            recipe.workers,
            make_env(&data_scenario, env_config.mode),
        )?;
        let model = CnnDiscriminator::new(image[1], image[2], recipe.discriminator.seed)?;
        train_theta_on(model, &examples, &groups, &recipe.discriminator, loss_png)
    })?;

    // The bundle (always rewritten so that it matches the files).
    let spec = BundleSpec {
        // The PDDL action's name (the folder is `edge-push`).
        name: "edgepush".into(),
        arguments: EDGE_PUSH_ARGUMENTS.map(String::from).to_vec(),
        operator: EDGE_PUSH_OPERATOR.into(),
        // The sub-goal is the mean of the pair's effects: a few cm of spread.
        epsilon: 0.05,
        k: recipe.optimism.k,
        state: state_space.clone(),
        goal: goal_space,
        observation: observation.clone(),
        action: action.clone(),
        threshold: f64::from(recipe.discriminator.threshold),
        discriminator_input: orl_skills::DiscriminatorInput::Observation,
        planning: Some(format!(
            "{EDGE_PUSH_PLANNING}\n{}",
            crate::bundle_writer::target_size_line(&scenario, &env_config.object)?
        )),
        motion: Some(crate::bundle_writer::edge_push_motion_table(
            &probe.motion(),
        )),
    };
    let bundle = write_bundle(out, &spec)?;
    log(format!("bundle {} opens", out.display()));

    let optimism = optimism_stage(
        &stages,
        out,
        &dataset,
        &bundle.manifest.spaces.state,
        |generator| {
            measure_edge_push_optimism(
                &data_scenario,
                generator,
                &recipe.optimism,
                &recipe.data,
                &state_space,
                recipe.workers,
                make(&data_scenario, env_config.mode),
            )
        },
    )?;

    let ppo = ppo_stage(
        &mut stages,
        options,
        &recipe.ppo,
        vec_envs(recipe.training_envs, || {
            EdgePushEnv::new(scenario.clone(), env_config.clone())
        }),
    )?;

    let report = EdgePushReport {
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
    write_reports(out, &report, &edge_push_report_markdown(&report))?;
    Ok(report)
}

/// `report.md` of an EdgePush report.
pub fn edge_push_report_markdown(r: &EdgePushReport) -> String {
    let mut s = String::from("# EdgePush bundle report\n\n");
    if let Some(t) = &r.training {
        s += &format!(
            "## Training\n\nSAC, {} environment steps ({} demonstrated), {} episodes; success of the last 100 training episodes {}.\n\n![learning curve](curve.png)\n\n",
            t.steps,
            r.recipe.sac.demonstration_steps,
            t.episodes,
            pct(t.last_100_success_rate)
        );
        if let Some(p) = &r.ppo {
            s += &ppo_markdown(p);
        }
    }
    s += "## Evaluation (deterministic policy.onnx)\n\n";
    s += &evaluations_markdown(
        &r.evaluation,
        r.arm_evaluation.as_ref(),
        r.in_reach_evaluation.as_ref(),
    );
    let d = &r.dataset;
    s += &format!(
        "\n## Dataset\n\n{} initial states x {} episodes = {} records; {} successful; {} with a success. x_g of a pair = mean [x, y] of its successful effect states (EdgePush's sub-goal is implicit: the nearest edge).\n\n",
        d.pairs,
        d.episodes_per_pair,
        d.records,
        pct(d.success_rate),
        d.pairs_with_success
    );
    let (t, v) = (&r.theta.train, &r.theta.validation);
    s += &format!(
        "## Θ (CNN on each episode's first label image; validation = held-out initial states)\n\n| split | examples | positive rate | accuracy | balanced accuracy | majority baseline |\n|---|---|---|---|---|---|\n| train | {} | {} | {} | {} | {} |\n| validation | {} | {} | {} | {} | {} |\n\nCeiling of any function of the pair on these validation labels (each pair's majority label): {}.\n\n![Θ loss](discriminator_loss.png)\n\n",
        t.examples,
        pct(t.positive_rate),
        pct(t.accuracy),
        pct(t.balanced_accuracy),
        pct(t.majority_accuracy),
        v.examples,
        pct(v.positive_rate),
        pct(v.accuracy),
        pct(v.balanced_accuracy),
        pct(v.majority_accuracy),
        r.theta
            .validation_pair_ceiling
            .map_or_else(|| "not recorded".into(), pct)
    );
    let o = &r.optimism;
    s += &format!(
        "## σ: predicted optimism against execution\n\n{} fresh initial states, {} answered, {} rollouts each (hidden parameters redrawn); predicate: a free edge grasp of the case's object (its size, whatever a rollout drew) reachable by IK.\n\nmean predicted η {} (neighbourhood share {}), mean measured {}, mean |η - measured| {}, rollout success {}.\n",
        o.config.initial_states,
        o.answered,
        o.config.rollouts,
        opt(o.mean_predicted),
        opt(o.mean_expected),
        opt(o.mean_measured),
        opt(o.mean_absolute_error),
        opt(o.mean_success_rate)
    );
    s
}
