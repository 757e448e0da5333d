//! The data pipeline of a skill bundle on Retrieve: data generation is deterministic for any
//! number of workers and resumes after a flush; a written bundle opens with
//! `orl_skills::SkillBundle::open` and holds what was written; the whole recipe runs end to end
//! on a tiny budget (ignored: about a minute).

use crate::common;

use std::path::{Path, PathBuf};

use orl_skill_envs::{Env, RetrieveConfig, RetrieveEnv};
use orl_skills::{SkillBundle, SubGoalDataset};
use orl_training::bundle_writer::{RETRIEVE_ARGUMENTS, RETRIEVE_OPERATOR, RETRIEVE_PLANNING};
use orl_training::datagen::{retrieve_goal_space, retrieve_state_space};
use orl_training::export::ExportNames;
use orl_training::{
    Actor, BundleSpec, DataConfig, DiscriminatorNet, MlpDiscriminator, OnnxActor, RecipeOptions,
    RetrieveRecipe, Sac, SacActor, SacConfig, Stage, export_policy_onnx, generate_dataset,
    run_retrieve, write_bundle,
};

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/retrieve-released.toml")
}

/// Short episodes keep the simulated time small.
fn env_config() -> RetrieveConfig {
    RetrieveConfig {
        max_steps: 2,
        ..RetrieveConfig::default()
    }
}

/// The policy's observation of a dataset record.
fn observation(env: &RetrieveEnv, state: &[f64], goal: &[f64]) -> Vec<f32> {
    let s: Vec<f32> = state.iter().map(|&v| v as f32).collect();
    env.policy_observation(&s.try_into().unwrap(), [goal[0] as f32, goal[1] as f32])
}

/// An untrained SAC actor exported to `dir/policy.onnx`.
fn untrained_policy(dir: &Path) -> (Sac, PathBuf) {
    let env = RetrieveEnv::load(scenario_path(), env_config()).unwrap();
    let config = SacConfig {
        hidden: vec![16, 16],
        seed: 3,
        ..SacConfig::default()
    };
    let sac = Sac::new(&config, env.observation_space(), 3).unwrap();
    let file = dir.join("policy.onnx");
    let observation_len = env.observation_space().len();
    export_policy_onnx(sac.actor(), observation_len, &ExportNames::policy(), &file).unwrap();
    (sac, file)
}

fn generate(dir: &Path, policy: &Path, data: &DataConfig, workers: usize) -> SubGoalDataset {
    let scenario = orl_scenario::Scenario::load(scenario_path()).unwrap();
    generate_dataset(&scenario, data, dir, workers, || {
        let env = RetrieveEnv::new(scenario.clone(), env_config())?;
        let actor = OnnxActor::load(policy, env.observation_space(), env.action_space())?;
        Ok((env, actor))
    })
    .unwrap()
}

fn tiny_data() -> DataConfig {
    DataConfig {
        pairs: 4,
        episodes_per_pair: 2,
        flush_every: 2,
        seed: 11,
        ..DataConfig::default()
    }
}

#[test]
fn datagen_is_deterministic_across_workers_and_resumes() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("datagen");
    let (sac, policy) = untrained_policy(&dir);
    let data = tiny_data();
    let one = generate(&dir.join("one"), &policy, &data, 1);
    let two = generate(&dir.join("two"), &policy, &data, 2);
    assert_eq!(one, two, "the dataset depends on the worker count");
    assert_eq!(one.pairs(), 4);
    assert_eq!(one.records(), 8);
    // Pairs differ from each other, episodes of a pair share x0 and x_g.
    assert_ne!(one.initial_state(0), one.initial_state(1));
    // Cups come from the data's wider range, not the scenario's.
    for i in 0..one.pairs() {
        let x = one.initial_state(i)[3];
        assert!((0.5..=1.2).contains(&x), "cup x {x}");
    }
    // Resuming: two pairs, then the rest, equals the whole in one go.
    let partial = DataConfig {
        pairs: 2,
        ..data.clone()
    };
    generate(&dir.join("resumed"), &policy, &partial, 2);
    let resumed = generate(&dir.join("resumed"), &policy, &data, 2);
    assert_eq!(one, resumed, "a resumed dataset differs");
    // The burn actor and its ONNX export act alike on the data's observations.
    let env = RetrieveEnv::load(scenario_path(), env_config()).unwrap();
    let mut burn = SacActor::new(&sac, env.action_space());
    let mut onnx = OnnxActor::load(&policy, env.observation_space(), env.action_space()).unwrap();
    for i in 0..one.pairs() {
        let obs = observation(&env, one.initial_state(i), one.sub_goal(i));
        let (a, b) = (burn.act(&obs).unwrap(), onnx.act(&obs).unwrap());
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-5, "burn {a:?} vs onnx {b:?}");
        }
    }
}

#[test]
fn a_written_bundle_opens_and_holds_its_data() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("bundle");
    let (_, policy) = untrained_policy(&dir);
    let data = DataConfig {
        pairs: 2,
        ..tiny_data()
    };
    let dataset = generate(&dir.join("dataset"), &policy, &data, 2);
    let env = RetrieveEnv::load(scenario_path(), env_config()).unwrap();
    let state = retrieve_state_space(&env);
    MlpDiscriminator::new(&state, 5)
        .export_onnx(
            &ExportNames::discriminator(),
            &dir.join("discriminator.onnx"),
        )
        .unwrap();
    let spec = BundleSpec {
        name: "retrieve".into(),
        arguments: RETRIEVE_ARGUMENTS.map(String::from).to_vec(),
        operator: RETRIEVE_OPERATOR.into(),
        epsilon: 0.05,
        k: 10,
        state: state.clone(),
        goal: retrieve_goal_space(&env),
        observation: env.observation_space().clone(),
        action: env.action_space().clone(),
        threshold: 0.5,
        discriminator_input: orl_skills::DiscriminatorInput::State,
        planning: Some(RETRIEVE_PLANNING.into()),
        motion: None,
    };
    write_bundle(&dir, &spec).unwrap_or_else(|e| panic!("{e}"));
    let mut bundle = SkillBundle::open(&dir).unwrap_or_else(|e| panic!("{e}"));
    let m = &bundle.manifest;
    assert_eq!(m.name, "retrieve");
    assert_eq!(m.epsilon, 0.05);
    assert_eq!(m.k, 10);
    assert_eq!(m.spaces.state.len(), 6);
    assert_eq!(m.spaces.goal.len(), 2);
    assert_eq!(m.spaces.observation.len(), 12);
    assert!(m.policy.goal_input.is_none());
    assert!(m.operator.contains("(CanRetrieveTo ?x_0 ?x_g)"));
    assert_eq!(m.spaces.state.low()[0], f64::from(state.low[0]));
    assert_eq!(bundle.sub_goals.dataset(), &dataset);
    // The bundle's models run on the data's states and observations.
    let x0: Vec<f32> = dataset.initial_state(0).iter().map(|&v| v as f32).collect();
    let p = bundle.discriminator.success_probability(&x0).unwrap();
    assert!((0.0..=1.0).contains(&p));
    let env = RetrieveEnv::load(scenario_path(), env_config()).unwrap();
    let obs = observation(&env, dataset.initial_state(0), dataset.sub_goal(0));
    let a = bundle.policy.act(&obs, None).unwrap();
    assert!(a.len() == 3 && a.iter().all(|v| (-1.0..=1.0).contains(v)));
}

/// The whole recipe on a tiny budget; writes the bundle under cargo's test scratch folder
/// and prints the report. `cargo test --profile test -p orl-training --test integration --
/// pipeline:: --ignored`.
#[test]
#[ignore = "about a minute: SAC, evaluation in both modes, data, Θ, optimism"]
fn tiny_recipe_end_to_end() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("recipe");
    let text = format!(
        r#"scenario = "{}"
workers = 2
[sac]
total_steps = 300
learning_starts = 100
batch_size = 64
checkpoint_every = 150
hidden = [32, 32]
[selection]
episodes = 4
from_steps = 150
[env]
max_steps = 3
[evaluation]
episodes = 20
arm_episodes = 2
in_reach_episodes = 2
[data]
pairs = 10
episodes_per_pair = 3
flush_every = 5
[discriminator]
epochs = 5
[heatmap]
cells = [40, 20]
[ppo]
total_steps = 128
n_steps = 32
batch_size = 32
checkpoint_every = 128
[optimism]
initial_states = 5
rollouts = 2
"#,
        scenario_path().display()
    );
    let recipe = RetrieveRecipe::parse(&text, Path::new("tiny.toml")).unwrap();
    let options = RecipeOptions {
        out: dir.join("retrieve"),
        run_dir: dir.join("run"),
        force: Vec::new(),
    };
    let report = run_retrieve(&recipe, &options).unwrap_or_else(|e| panic!("{e}"));
    println!(
        "{}",
        std::fs::read_to_string(dir.join("retrieve/report.md")).unwrap()
    );
    assert_eq!(report.evaluation.episodes, 20);
    assert_eq!(report.dataset.records, 30);
    // PPO ran beside SAC on the same environments: 4 rollouts of 2 x 32 steps.
    let ppo = report.ppo.as_ref().unwrap();
    assert!(ppo.episodes > 0 && ppo.steps == 128, "{ppo:?}");
    let selection = report
        .training
        .as_ref()
        .unwrap()
        .selection
        .as_ref()
        .unwrap();
    let scored: Vec<u64> = selection.scores.iter().map(|c| c.steps).collect();
    assert_eq!(scored, [150, 300], "both checkpoints scored");
    assert!(scored.contains(&selection.selected_steps));
    for f in [
        "skill.toml",
        "policy.onnx",
        "discriminator.onnx",
        "dataset/format.toml",
        "curve.png",
        "curve_sac.csv",
        "curve_ppo.csv",
        "ppo.json",
        "discriminator_loss.png",
        "heatmap.png",
        "report.json",
        "report.md",
        "training.json",
    ] {
        assert!(dir.join("retrieve").join(f).is_file(), "{f} missing");
    }
    SkillBundle::open(&dir.join("retrieve")).unwrap();
    // A rerun skips every stage and reports the same figures; forcing the heatmap redoes
    // only it.
    let again = run_retrieve(&recipe, &options).unwrap();
    assert_eq!(again.evaluation, report.evaluation);
    assert_eq!(again.theta, report.theta);
    assert_eq!(
        again.training, report.training,
        "the training summary is kept"
    );
    let forced = RecipeOptions {
        force: vec![Stage::Heatmap],
        ..options
    };
    assert_eq!(
        run_retrieve(&recipe, &forced).unwrap().dataset,
        report.dataset
    );
}
