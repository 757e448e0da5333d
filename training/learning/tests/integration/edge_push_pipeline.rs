//! The EdgePush data pipeline: the image policy exports with the manifest's
//! `[batch, 1, 48, 64]` observation and runs through `orl_skills::Policy`; data generation is
//! the same for any number of workers; a written bundle (Θ on observations) opens with
//! `orl_skills::SkillBundle::open`; the whole recipe runs on a tiny budget (ignored).

use crate::common;

use std::path::{Path, PathBuf};

use orl_skill_envs::{EdgePushConfig, EdgePushEnv, Env};
use orl_skills::{SkillBundle, SubGoalDataset};
use orl_training::bundle_writer::{EDGE_PUSH_ARGUMENTS, EDGE_PUSH_OPERATOR, EDGE_PUSH_PLANNING};
use orl_training::edge_push_data::{
    EdgePushDataConfig, edge_push_goal_space, edge_push_observation_space, edge_push_state_space,
    generate_edge_push_dataset, labelled_initial_observations,
};
use orl_training::export::ExportNames;
use orl_training::{
    BundleSpec, CnnDiscriminator, DiscriminatorNet, EdgePushRecipe, OnnxActor, RecipeOptions, Sac,
    SacConfig, export_image_policy_onnx, run_edge_push, write_bundle,
};

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/edge-push.toml")
}

/// The data's scenario of the recipe: the plate among the cup and the bar.
fn clutter_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/edge-push-clutter.toml")
}

/// Two pushes an episode keep the simulated time small.
fn env_config() -> EdgePushConfig {
    EdgePushConfig {
        max_steps: 2,
        ..EdgePushConfig::default()
    }
}

/// An untrained SAC actor on the label image, exported to `dir/policy.onnx`.
fn untrained_policy(dir: &Path) -> PathBuf {
    let env = EdgePushEnv::load(scenario_path(), env_config()).unwrap();
    let config = SacConfig {
        hidden: vec![16, 16],
        seed: 3,
        ..SacConfig::default()
    };
    let sac = Sac::new(&config, env.observation_space(), 3).unwrap();
    let file = dir.join("policy.onnx");
    export_image_policy_onnx(sac.actor(), [1, 48, 64], &ExportNames::policy(), &file).unwrap();
    file
}

fn generate(
    dir: &Path,
    policy: &Path,
    data: &EdgePushDataConfig,
    workers: usize,
) -> SubGoalDataset {
    generate_in(&scenario_path(), dir, policy, data, workers)
}

fn generate_in(
    scenario: &Path,
    dir: &Path,
    policy: &Path,
    data: &EdgePushDataConfig,
    workers: usize,
) -> SubGoalDataset {
    let scenario = orl_scenario::Scenario::load(scenario).unwrap();
    let probe = EdgePushEnv::new(scenario.clone(), env_config()).unwrap();
    let space = edge_push_state_space(&scenario, &probe).unwrap();
    let observation = edge_push_observation_space(&probe).unwrap();
    generate_edge_push_dataset(&scenario, data, &space, dir, workers, || {
        let env = EdgePushEnv::new(scenario.clone(), env_config())?;
        let actor = OnnxActor::load(policy, &observation, env.action_space())?;
        Ok((env, actor))
    })
    .unwrap()
}

fn tiny_data() -> EdgePushDataConfig {
    EdgePushDataConfig {
        pairs: 3,
        episodes_per_pair: 2,
        flush_every: 2,
        ..EdgePushDataConfig::default()
    }
}

/// x0, x_g, effect states and success of every pair, flat over episodes.
type Columns = (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<bool>);

fn columns(d: &SubGoalDataset) -> Columns {
    let n = d.shape().effects_per_pair;
    let p = 0..d.pairs();
    (
        p.clone().map(|i| d.initial_state(i).to_vec()).collect(),
        p.clone().map(|i| d.sub_goal(i).to_vec()).collect(),
        p.clone()
            .flat_map(|i| (0..n).map(move |j| d.effect_state(i, j).to_vec()))
            .collect(),
        p.flat_map(|i| (0..n).map(move |j| d.success(i, j)))
            .collect(),
    )
}

#[test]
fn edge_push_data_is_the_same_for_one_and_two_workers_and_the_bundle_opens() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("edge-push-data");
    let policy = untrained_policy(&dir);
    let one = generate(&dir.join("one"), &policy, &tiny_data(), 1);
    let two = generate(&dir.join("two"), &policy, &tiny_data(), 2);
    assert_eq!(one.pairs(), 3);
    assert_eq!(columns(&one), columns(&two));
    // x0 is a pose on the low table; each pair's sub-goal is the mean of its successful
    // effects, or x0's position when none succeeded.
    let (x0, goals, effects, success) = columns(&one);
    for (i, (x, g)) in x0.iter().zip(&goals).enumerate() {
        assert!(
            (0.25..1.25).contains(&x[0]) && (-0.25..0.25).contains(&x[1]),
            "{x:?}"
        );
        let ok: Vec<&Vec<f64>> = (0..2)
            .filter(|&j| success[2 * i + j])
            .map(|j| &effects[2 * i + j])
            .collect();
        let want = if ok.is_empty() {
            vec![x[0], x[1]]
        } else {
            (0..2)
                .map(|k| ok.iter().map(|e| e[k]).sum::<f64>() / ok.len() as f64)
                .collect()
        };
        assert!((g[0] - want[0]).abs() < 1e-12 && (g[1] - want[1]).abs() < 1e-12);
    }

    // The bundle: the image policy, a CNN Θ on observations, the dataset.
    let bundle_dir = dir.join("bundle");
    std::fs::create_dir_all(&bundle_dir).unwrap();
    std::fs::copy(&policy, bundle_dir.join("policy.onnx")).unwrap();
    CnnDiscriminator::new(48, 64, 1)
        .unwrap()
        .export_onnx(
            &ExportNames::discriminator(),
            &bundle_dir.join("discriminator.onnx"),
        )
        .unwrap();
    generate(&bundle_dir.join("dataset"), &policy, &tiny_data(), 2);
    let scenario = orl_scenario::Scenario::load(scenario_path()).unwrap();
    let probe = EdgePushEnv::new(scenario.clone(), env_config()).unwrap();
    let state = edge_push_state_space(&scenario, &probe).unwrap();
    let spec = BundleSpec {
        name: "edgepush".into(),
        arguments: EDGE_PUSH_ARGUMENTS.map(String::from).to_vec(),
        operator: EDGE_PUSH_OPERATOR.into(),
        epsilon: 0.05,
        k: 2,
        goal: edge_push_goal_space(&state),
        state,
        observation: edge_push_observation_space(&probe).unwrap(),
        action: probe.action_space().clone(),
        threshold: 0.5,
        discriminator_input: orl_skills::DiscriminatorInput::Observation,
        planning: Some(EDGE_PUSH_PLANNING.into()),
        motion: None,
    };
    let mut bundle = write_bundle(&bundle_dir, &spec).unwrap();
    let reopened = SkillBundle::open(&bundle_dir).unwrap();
    assert_eq!(reopened.manifest.spaces.observation.shape(), &[1, 48, 64]);
    assert_eq!(reopened.sub_goals.dataset().pairs(), 3);
    // Θ answers on a real first observation.
    let mut env = EdgePushEnv::new(scenario, env_config()).unwrap();
    let obs = env.reset(11).unwrap();
    let p = bundle.discriminator.success_probabilities(&obs).unwrap();
    assert!(p.len() == 1 && (0.0..=1.0).contains(&p[0]), "{p:?}");
}

#[test]
#[ignore = "a few minutes: SAC with demonstrations, evaluation in both modes, data, Θ, optimism"]
fn tiny_edge_push_recipe_end_to_end() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("edge-push-recipe");
    let text = format!(
        r#"scenario = "{}"
workers = 2
[sac]
total_steps = 200
demonstration_steps = 60
learning_starts = 60
batch_size = 32
checkpoint_every = 100
hidden = [32, 32]
[env]
max_steps = 3
[evaluation]
episodes = 10
arm_episodes = 1
in_reach_episodes = 2
[data]
pairs = 6
episodes_per_pair = 2
flush_every = 3
scenario = "{}"
[discriminator]
epochs = 3
[ppo]
total_steps = 128
n_steps = 32
batch_size = 32
checkpoint_every = 128
[optimism]
initial_states = 3
rollouts = 2
k = 3
"#,
        scenario_path().display(),
        clutter_path().display()
    );
    let recipe = EdgePushRecipe::parse(&text, Path::new("tiny.toml")).unwrap();
    let options = RecipeOptions {
        out: dir.join("edge-push"),
        run_dir: dir.join("run"),
        force: Vec::new(),
    };
    let report = run_edge_push(&recipe, &options).unwrap_or_else(|e| panic!("{e}"));
    println!(
        "{}",
        std::fs::read_to_string(dir.join("edge-push/report.md")).unwrap()
    );
    assert_eq!(report.evaluation.episodes, 10);
    assert_eq!(report.dataset.records, 12);
    assert_eq!(
        report.theta.train.examples + report.theta.validation.examples,
        12
    );
    let bundle = SkillBundle::open(&dir.join("edge-push")).unwrap();
    assert_eq!(bundle.manifest.name, "edgepush");
    // PPO ran beside SAC; both curves are kept beside the bundle.
    assert!(report.ppo.as_ref().is_some_and(|p| p.episodes > 0));
    for f in ["curve_sac.csv", "curve_ppo.csv", "ppo.json", "curve.png"] {
        assert!(dir.join("edge-push").join(f).is_file(), "{f}");
    }
    let again = run_edge_push(&recipe, &options).unwrap();
    assert_eq!(again.theta, report.theta);
}

/// With `object_x` / `object_y` set, every x0 lies in those ranges (outside the scenario's
/// own, x in [0.5, 0.7]) and the data still does not depend on the number of workers.
#[test]
fn edge_push_data_redraws_x0_from_the_given_ranges() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("edge-push-wide");
    let policy = untrained_policy(&dir);
    let data = EdgePushDataConfig {
        object_x: Some([0.9, 1.1]),
        object_y: Some([-0.1, 0.1]),
        ..tiny_data()
    };
    let one = generate(&dir.join("one"), &policy, &data, 1);
    let two = generate(&dir.join("two"), &policy, &data, 2);
    assert_eq!(columns(&one), columns(&two));
    for x in columns(&one).0 {
        assert!(
            (0.9..=1.1).contains(&x[0]) && (-0.1..=0.1).contains(&x[1]),
            "{x:?}"
        );
    }
    let bad = EdgePushDataConfig {
        object_x: Some([1.1, 0.9]),
        ..tiny_data()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("data.object_x"), "{e}");
}

/// Data drawn from the clutter scenario does not depend on the number of workers, and Θ's
/// images of it show the other objects: more object pixels than the plain scenario's,
/// from the same seeds.
#[test]
fn edge_push_data_from_the_clutter_scenario_shows_the_other_objects() {
    if common::runtime().is_none() {
        return;
    }
    let dir = common::scratch("edge-push-clutter");
    let policy = untrained_policy(&dir);
    let data = tiny_data();
    let one = generate_in(&clutter_path(), &dir.join("one"), &policy, &data, 1);
    let two = generate_in(&clutter_path(), &dir.join("two"), &policy, &data, 2);
    assert_eq!(columns(&one), columns(&two));
    let plain = generate(&dir.join("plain"), &policy, &data, 1);
    let object_pixels = |path: &Path, dataset: &SubGoalDataset| {
        let scenario = orl_scenario::Scenario::load(path).unwrap();
        let (images, _) = labelled_initial_observations(&scenario, dataset, &data, 1, || {
            Ok(EdgePushEnv::new(scenario.clone(), env_config())?)
        })
        .unwrap();
        images.inputs.iter().filter(|&&v| v == 2.0).count()
    };
    let (cluttered, alone) = (
        object_pixels(&clutter_path(), &one),
        object_pixels(&scenario_path(), &plain),
    );
    assert!(cluttered > alone, "{cluttered} object pixels vs {alone}");
}
