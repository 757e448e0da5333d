//! The same seeds give bit-identical trajectories on one thread and on two.

use std::path::PathBuf;

use orl_skill_envs::{EdgePushConfig, EdgePushEnv, Env, RetrieveConfig, RetrieveEnv, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn scenario(name: &str) -> orl_scenario::Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    orl_scenario::Scenario::load(path).unwrap()
}

/// Rolls `steps` random actions (fixed stream) through a `VecEnv` on `threads` threads and
/// returns every observation and reward bit pattern.
fn rollout<E: Env>(envs: Vec<E>, threads: usize, steps: usize) -> Vec<u32> {
    let mut v = VecEnv::new(envs, 42)
        .unwrap()
        .with_threads(threads)
        .unwrap();
    let space = v.action_space().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut bits: Vec<u32> = v.reset().unwrap().iter().map(|x| x.to_bits()).collect();
    for _ in 0..steps {
        let actions: Vec<f32> = (0..v.len())
            .flat_map(|_| space.low.iter().zip(&space.high))
            .map(|(lo, hi)| rng.random_range(*lo..=*hi))
            .collect();
        let s = v.step(&actions).unwrap();
        bits.extend(s.observations.iter().map(|x| x.to_bits()));
        bits.extend(s.rewards.iter().map(|x| x.to_bits()));
        for info in &s.infos {
            let p = info.effect.object.translation.vector;
            bits.extend([p.x, p.y, p.z].map(|x| (x as f32).to_bits()));
        }
    }
    bits
}

#[test]
fn retrieve_is_bit_identical_on_one_and_two_threads() {
    let make = || -> Vec<RetrieveEnv> {
        (0..3)
            .map(|_| RetrieveEnv::new(scenario("retrieve"), RetrieveConfig::default()).unwrap())
            .collect()
    };
    let one = rollout(make(), 1, 3);
    let two = rollout(make(), 2, 3);
    assert_eq!(one, two);
    // And the seeds matter.
    let mut a = RetrieveEnv::new(scenario("retrieve"), RetrieveConfig::default()).unwrap();
    assert_ne!(a.reset(1).unwrap(), a.reset(2).unwrap());
}

#[test]
fn edge_push_is_bit_identical_on_one_and_two_threads() {
    let make = || -> Vec<EdgePushEnv> {
        (0..2)
            .map(|_| EdgePushEnv::new(scenario("edge-push"), EdgePushConfig::default()).unwrap())
            .collect()
    };
    let one = rollout(make(), 1, 3);
    let two = rollout(make(), 2, 3);
    assert_eq!(one, two);
}

#[test]
fn the_arm_mode_is_bit_identical_on_one_and_two_threads_too() {
    let make = || -> Vec<RetrieveEnv> {
        (0..2)
            .map(|_| {
                RetrieveEnv::new(
                    scenario("retrieve"),
                    RetrieveConfig {
                        mode: orl_skill_envs::ExecutionMode::Arm,
                        ..RetrieveConfig::default()
                    },
                )
                .unwrap()
            })
            .collect()
    };
    assert_eq!(rollout(make(), 1, 2), rollout(make(), 2, 2));
}
