//! Environment steps per second of Retrieve and EdgePush, kinematic mode on 1 and 2
//! threads and arm mode on 1, with random actions and automatic resets.
//!
//! `cargo bench -p orl-skill-envs --bench env_steps` prints one line per case.

use std::path::PathBuf;
use std::time::Instant;

use orl_skill_envs::{
    EdgePushConfig, EdgePushEnv, Env, ExecutionMode, RetrieveConfig, RetrieveEnv, VecEnv,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn scenario(name: &str) -> orl_scenario::Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    orl_scenario::Scenario::load(path).expect("scenario")
}

fn measure<E: Env>(label: &str, envs: Vec<E>, threads: usize, steps: usize) {
    let mut v = VecEnv::new(envs, 1).unwrap().with_threads(threads).unwrap();
    let space = v.action_space().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    v.reset().unwrap();
    let (mut episodes, mut successes) = (0, 0);
    let start = Instant::now();
    for _ in 0..steps {
        let actions: Vec<f32> = (0..v.len())
            .flat_map(|_| space.low.iter().zip(&space.high))
            .map(|(lo, hi)| rng.random_range(*lo..=*hi))
            .collect();
        let s = v.step(&actions).unwrap();
        for (i, info) in s.infos.iter().enumerate() {
            if s.terminated[i] || s.truncated[i] {
                episodes += 1;
                successes += usize::from(info.success);
            }
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let n = steps * v.len();
    println!(
        "{label:<28} threads {threads}: {:>8.1} env steps/s ({n} steps in {secs:.2} s, {episodes} episodes, {successes} successes)",
        n as f64 / secs
    );
}

fn main() {
    let retrieve = |mode, n| -> Vec<RetrieveEnv> {
        (0..n)
            .map(|_| {
                RetrieveEnv::new(
                    scenario("retrieve"),
                    RetrieveConfig {
                        mode,
                        ..RetrieveConfig::default()
                    },
                )
                .unwrap()
            })
            .collect()
    };
    let edge_push = |mode, n| -> Vec<EdgePushEnv> {
        (0..n)
            .map(|_| {
                EdgePushEnv::new(
                    scenario("edge-push"),
                    EdgePushConfig {
                        mode,
                        ..EdgePushConfig::default()
                    },
                )
                .unwrap()
            })
            .collect()
    };
    for threads in [1, 2] {
        measure(
            "retrieve kinematic",
            retrieve(ExecutionMode::Kinematic, 8),
            threads,
            25,
        );
        measure(
            "edge-push kinematic",
            edge_push(ExecutionMode::Kinematic, 8),
            threads,
            25,
        );
    }
    measure("retrieve arm", retrieve(ExecutionMode::Arm, 2), 1, 5);
    measure("edge-push arm", edge_push(ExecutionMode::Arm, 2), 1, 5);
}
