//! Success of the scripted EdgePush demonstrator over seeded episodes, beside a uniformly
//! random policy on the same seeds:
//! `cargo run --profile test -p orl-skill-envs --example env_studies -- edge_push_expert [episodes] [kinematic|kinematic_in_reach|arm]`.

use orl_skill_envs::{EdgePushConfig, EdgePushEnv, Env, ExecutionMode};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Default)]
struct Tally {
    success: usize,
    fell: usize,
    failures: usize,
    steps: u64,
    success_steps: u64,
    /// Execution failures by message, numbers masked.
    kinds: std::collections::BTreeMap<String, usize>,
}

fn run(
    env: &mut EdgePushEnv,
    episodes: u64,
    mut policy: impl FnMut(&EdgePushEnv) -> Vec<f32>,
) -> Result<Tally, Box<dyn std::error::Error>> {
    let mut t = Tally::default();
    for seed in 0..episodes {
        env.reset(1_000_000 + seed)?;
        loop {
            let action = policy(env);
            let step = env.step(&action)?;
            t.steps += 1;
            if step.terminated || step.truncated {
                if step.info.success {
                    t.success += 1;
                    t.success_steps += u64::from(step.info.episode_step);
                }
                t.fell += usize::from(step.info.off_table);
                if let Some(f) = &step.info.execution_failure {
                    t.failures += 1;
                    // Numbers masked, so that failures of one kind count together.
                    let kind: String = f
                        .chars()
                        .map(|c| if c.is_ascii_digit() { '#' } else { c })
                        .take(200)
                        .collect();
                    *t.kinds.entry(kind).or_default() += 1;
                }
                break;
            }
        }
    }
    Ok(t)
}

fn print(name: &str, t: &Tally, episodes: u64, seconds: f64) {
    let n = episodes as f64;
    println!(
        "{name}: {episodes} episodes: success {:.3}, off table {:.3}, execution failures {}, {:.2} steps/episode, {:.2} steps/success, {seconds:.1} s",
        t.success as f64 / n,
        t.fell as f64 / n,
        t.failures,
        t.steps as f64 / n,
        t.success_steps as f64 / t.success.max(1) as f64,
    );
    for (kind, count) in &t.kinds {
        println!("  {count} x {kind}");
    }
}

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let mut config = EdgePushConfig::default();
    if let Some(mode) = args.next() {
        config.mode = mode.parse::<ExecutionMode>()?;
    }
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/edge-push.toml"
    );
    let mut env = EdgePushEnv::load(scenario, config)?;
    let started = std::time::Instant::now();
    let expert = run(&mut env, episodes, |env| {
        env.demonstration().expect("a running episode")
    })?;
    print("expert", &expert, episodes, started.elapsed().as_secs_f64());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let started = std::time::Instant::now();
    let random = run(&mut env, episodes, |_| {
        (0..3).map(|_| rng.random_range(0.0f32..=1.0)).collect()
    })?;
    print("random", &random, episodes, started.elapsed().as_secs_f64());
    Ok(())
}
