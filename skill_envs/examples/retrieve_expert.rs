//! Success of the scripted Retrieve demonstrator over seeded episodes:
//! `cargo run --profile test -p skill_envs --example retrieve_expert -- [episodes] [kinematic|kinematic_in_reach|arm]
//! [scenario.toml]` (default `scenarios/retrieve.toml`).

use skill_envs::{Env, ExecutionMode, RetrieveConfig, RetrieveEnv};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let mut config = RetrieveConfig::default();
    if let Some(mode) = args.next() {
        config.mode = mode.parse::<ExecutionMode>()?;
    }
    let scenario = args.next().unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/retrieve.toml").into()
    });
    let mut env = RetrieveEnv::load(&scenario, config)?;
    let (mut success, mut fell, mut steps) = (0, 0, 0);
    let started = std::time::Instant::now();
    for seed in 0..episodes {
        let mut obs = env.reset(1_000_000 + seed)?;
        loop {
            let action = env.demonstration().expect("running");
            let step = env.step(&action)?;
            steps += 1;
            if step.terminated || step.truncated {
                success += usize::from(step.info.success);
                fell += usize::from(step.info.off_table);
                if !step.info.success && episodes <= 40 {
                    println!(
                        "seed {seed}: fail obs0 {obs:?} last {:?} {:?}",
                        step.observation, step.info.execution_failure
                    );
                }
                break;
            }
            obs = step.observation;
        }
    }
    println!(
        "{episodes} episodes: success {:.3}, off table {:.3}, {:.2} steps/episode, {:.1} s",
        success as f64 / episodes as f64,
        fell as f64 / episodes as f64,
        steps as f64 / episodes as f64,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
