//! The exported ONNX models, loaded through `skills` (ONNX Runtime), agree with burn.

use crate::common;

use std::path::Path;

use orl_skill_envs::BoxSpace;
use orl_skills::{Discriminator, Policy, SkillManifest};
use orl_training::export::ExportNames;
use orl_training::{
    CnnDiscriminator, DiscriminatorNet, MlpDiscriminator, Ppo, PpoConfig, Sac, SacConfig,
    export_policy_onnx,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROWS: usize = 1000;
const TOLERANCE: f32 = 1e-5;

fn retrieve_space() -> BoxSpace {
    BoxSpace::vector(&[
        (0.0, 1.2),
        (-1.2, 1.2),
        (-0.5, 1.2),
        (-1.2, 1.2),
        (-3.2, 3.2),
    ])
}

/// A bundle folder around `dir/policy.onnx` and `dir/discriminator.onnx`.
fn manifest(dir: &Path, observation: &str, disc_input_space: &str) -> SkillManifest {
    std::fs::create_dir_all(dir.join("dataset")).unwrap();
    let text = format!(
        r#"format = 1
name = "retrieve"
arguments = ["?a"]
operator = "(:action Retrieve :parameters (?a) :precondition (Arm ?a) :effect (Arm ?a))"
epsilon = 0.05
k = 10

[versions]
orl = "0.1.0"
opset = 18
ort = "1.32.0"

[spaces.state]
shape = [5]
low = [0.0, -1.2, -0.5, -1.2, -3.2]
high = [1.2, 1.2, 1.2, 1.2, 3.2]

[spaces.goal]
shape = [2]
low = -1.2
high = 1.2

[spaces.observation]
{observation}

[spaces.action]
shape = [3]
low = -1.0
high = 1.0

[policy]
file = "policy.onnx"
action_scaling = "normalized"

[discriminator]
file = "discriminator.onnx"
input_space = "{disc_input_space}"
threshold = 0.5

[dataset]
dir = "dataset"
"#
    );
    std::fs::write(dir.join("skill.toml"), text).unwrap();
    SkillManifest::load(dir).unwrap_or_else(|e| panic!("{e}"))
}

fn random_rows(space: &BoxSpace, rows: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..rows)
        .flat_map(|_| {
            space
                .low
                .iter()
                .zip(&space.high)
                .map(|(l, h)| rng.random_range(*l..*h))
                .collect::<Vec<_>>()
        })
        .collect()
}

fn assert_close(what: &str, burn: &[f32], ort: &[f32]) {
    assert_eq!(burn.len(), ort.len(), "{what}: lengths");
    let worst = burn
        .iter()
        .zip(ort)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    eprintln!(
        "{what}: largest |burn - ort| = {worst:e} over {} values",
        burn.len()
    );
    assert!(
        worst <= TOLERANCE,
        "{what}: burn and ONNX Runtime differ by {worst}"
    );
}

const VECTOR_OBSERVATION: &str =
    "shape = [5]\nlow = [0.0, -1.2, -0.5, -1.2, -3.2]\nhigh = [1.2, 1.2, 1.2, 1.2, 3.2]";

#[test]
fn sac_policy_and_mlp_discriminator_match_onnx_runtime() {
    let Some(runtime) = common::runtime() else {
        return;
    };
    let dir = common::scratch("parity-mlp");
    let space = retrieve_space();
    let sac = Sac::new(
        &SacConfig {
            seed: 3,
            ..SacConfig::default()
        },
        &space,
        3,
    )
    .unwrap();
    export_policy_onnx(
        sac.actor(),
        5,
        &ExportNames::policy(),
        &dir.join("policy.onnx"),
    )
    .unwrap();
    let disc = MlpDiscriminator::new(&space, 4);
    disc.export_onnx(
        &ExportNames::discriminator(),
        &dir.join("discriminator.onnx"),
    )
    .unwrap();
    let m = manifest(&dir, VECTOR_OBSERVATION, "state");

    let obs = random_rows(&space, ROWS, 1);
    let mut policy = Policy::load(runtime, &m.policy, &m.spaces).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let burn_actions = sac.act(&obs, ROWS, true, &mut rng);
    assert_close(
        "SAC policy",
        &burn_actions,
        &policy.act_batch(&obs, None).unwrap(),
    );
    // Row by row too (the batch-1 path of the run-time side).
    let single = policy.act(&obs[..5], None).unwrap();
    assert_close("SAC policy, one row", &burn_actions[..3], &single);

    let mut onnx_disc =
        Discriminator::load(runtime, &m.discriminator, &m.spaces).unwrap_or_else(|e| panic!("{e}"));
    assert_close(
        "MLP discriminator",
        &disc.probabilities(&obs),
        &onnx_disc.success_probabilities(&obs).unwrap(),
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn ppo_policy_and_cnn_discriminator_match_onnx_runtime() {
    let Some(runtime) = common::runtime() else {
        return;
    };
    let dir = common::scratch("parity-cnn");
    let space = retrieve_space();
    let ppo = Ppo::new(
        &PpoConfig {
            seed: 5,
            ..PpoConfig::default()
        },
        &space,
        3,
    )
    .unwrap();
    export_policy_onnx(
        ppo.actor(),
        5,
        &ExportNames::policy(),
        &dir.join("policy.onnx"),
    )
    .unwrap();
    let cnn = CnnDiscriminator::new(48, 64, 6).unwrap();
    cnn.export_onnx(
        &ExportNames::discriminator(),
        &dir.join("discriminator.onnx"),
    )
    .unwrap();
    // The policy here sees the vector observation; the discriminator the depth image, so
    // write the policy's bundle first, then the image bundle with the CNN.
    let m = manifest(&dir, VECTOR_OBSERVATION, "state");
    let obs = random_rows(&space, ROWS, 2);
    let mut policy = Policy::load(runtime, &m.policy, &m.spaces).unwrap_or_else(|e| panic!("{e}"));
    assert_close(
        "PPO policy",
        &ppo.act_deterministic(&obs, ROWS),
        &policy.act_batch(&obs, None).unwrap(),
    );

    let image_dir = dir.join("image");
    std::fs::create_dir_all(&image_dir).unwrap();
    std::fs::copy(
        dir.join("discriminator.onnx"),
        image_dir.join("discriminator.onnx"),
    )
    .unwrap();
    std::fs::copy(dir.join("policy.onnx"), image_dir.join("policy.onnx")).unwrap();
    let m = manifest(
        &image_dir,
        "shape = [1, 48, 64]\nlow = 0.0\nhigh = 2.0",
        "observation",
    );
    let mut onnx_disc =
        Discriminator::load(runtime, &m.discriminator, &m.spaces).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let images: Vec<f32> = (0..ROWS * 48 * 64)
        .map(|_| rng.random_range(0..3u8) as f32)
        .collect();
    assert_close(
        "CNN discriminator",
        &cnn.probabilities(&images),
        &onnx_disc.success_probabilities(&images).unwrap(),
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn pooled_image_sac_policy_matches_onnx_runtime() {
    let Some(runtime) = common::runtime() else {
        return;
    };
    let dir = common::scratch("parity-pooled");
    let image = BoxSpace::uniform(vec![48, 64], 0.0, 2.0);
    let sac = Sac::new(
        &SacConfig {
            seed: 9,
            image_pool: 4,
            hidden: vec![64, 64],
            ..SacConfig::default()
        },
        &image,
        3,
    )
    .unwrap();
    orl_training::export::export_image_policy_onnx(
        sac.actor(),
        [1, 48, 64],
        &ExportNames::policy(),
        &dir.join("policy.onnx"),
    )
    .unwrap();
    MlpDiscriminator::new(&retrieve_space(), 4)
        .export_onnx(
            &ExportNames::discriminator(),
            &dir.join("discriminator.onnx"),
        )
        .unwrap();
    let m = manifest(&dir, "shape = [1, 48, 64]\nlow = 0.0\nhigh = 2.0", "state");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let rows = 200;
    let images: Vec<f32> = (0..rows * 48 * 64)
        .map(|_| rng.random_range(0..3u8) as f32)
        .collect();
    let mut policy = Policy::load(runtime, &m.policy, &m.spaces).unwrap_or_else(|e| panic!("{e}"));
    assert_close(
        "pooled SAC policy",
        &sac.act(&images, rows, true, &mut rng),
        &policy.act_batch(&images, None).unwrap(),
    );
    let _ = std::fs::remove_dir_all(dir);
}
