//! PPO on the point mass: it improves well past random, and a resumed run continues exactly.

use crate::common;

use common::{point_masses, scratch, success_rate};
use orl_training::{PpoConfig, RunDir, SacConfig, plot_runs, train_ppo, train_sac};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn small(total_steps: u64, checkpoint_every: u64) -> PpoConfig {
    PpoConfig {
        total_steps,
        n_steps: 128,
        batch_size: 128,
        learning_rate: 1e-3,
        checkpoint_every,
        seed: 11,
        ..PpoConfig::default()
    }
}

#[test]
fn ppo_learns_to_reach_the_goal() {
    let dir = scratch("ppo-learns");
    let run = RunDir::create(&dir).unwrap();
    let out = train_ppo(|seed| point_masses(8, seed), &small(40_960, 20_480), &run).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let random = success_rate(200, 99, |_| {
        vec![rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)]
    });
    let learned = success_rate(200, 99, |obs| out.ppo.act_deterministic(obs, 1));
    eprintln!("success: random {random:.2}, PPO {learned:.2}");
    assert!(
        learned > 0.8,
        "PPO success {learned} after 40,960 steps (random {random})"
    );
    assert!(out.losses.len() == 40, "{} updates", out.losses.len());
    // SAC beside PPO on one figure, from their run folders.
    let sac = RunDir::create(dir.join("sac")).unwrap();
    let sac_config = SacConfig {
        total_steps: 1_000,
        hidden: vec![32, 32],
        batch_size: 32,
        ..SacConfig::default()
    };
    train_sac(|seed| point_masses(4, seed), &sac_config, &sac).unwrap();
    let png = dir.join("both.png");
    plot_runs(&[("SAC", &sac), ("PPO", &run)], &png).unwrap();
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn ppo_resumes_exactly_from_a_checkpoint() {
    let config = small(2 * 512 * 2, 1024);
    let whole_dir = scratch("ppo-whole");
    let whole = RunDir::create(&whole_dir).unwrap();
    let uninterrupted = train_ppo(|seed| point_masses(4, seed), &config, &whole).unwrap();
    let cut_dir = scratch("ppo-cut");
    let cut = RunDir::create(&cut_dir).unwrap();
    train_ppo(
        |seed| point_masses(4, seed),
        &PpoConfig {
            total_steps: 1024,
            ..config.clone()
        },
        &cut,
    )
    .unwrap();
    let resumed = train_ppo(|seed| point_masses(4, seed), &config, &cut).unwrap();
    assert_eq!(resumed.resumed_from, Some(1024));
    assert_eq!(resumed.curve, uninterrupted.curve);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let obs: Vec<f32> = (0..64 * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
    assert_eq!(
        resumed.ppo.act_deterministic(&obs, 64),
        uninterrupted.ppo.act_deterministic(&obs, 64)
    );
    let _ = std::fs::remove_dir_all(whole_dir);
    let _ = std::fs::remove_dir_all(cut_dir);
}
