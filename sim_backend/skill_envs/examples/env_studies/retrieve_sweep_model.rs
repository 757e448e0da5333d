//! How far the sweep demonstrator expects the cup to go from where it goes:
//! `env_studies retrieve_sweep_model [episodes] [kinematic|kinematic_in_reach|arm]
//! [scenario.toml]` (default 100 episodes, kinematic, `scenarios/retrieve.toml`). Each step of
//! the demonstrator is compared with `RetrieveEnv::expected_cup_end`: the error's quantiles,
//! split by whether the cup stayed on its table, and each step that left it off the table or
//! tipped over printed with its action.

use orl_skill_envs::{Env, ExecutionMode, RetrieveAction, RetrieveConfig, RetrieveEnv};

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let mode = args
        .next()
        .map(|m| m.parse::<ExecutionMode>())
        .transpose()?
        .unwrap_or(ExecutionMode::Kinematic);
    let scenario = args.next().unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/retrieve.toml").into()
    });
    let config = RetrieveConfig {
        mode,
        action: RetrieveAction::Sweep,
        ..RetrieveConfig::default()
    };
    let mut env = RetrieveEnv::load(&scenario, config)?;
    let (mut kept, mut lost) = (Vec::new(), Vec::new());
    let (mut toppled, mut refused) = (0usize, 0usize);
    for seed in 0..episodes {
        let mut obs = env.reset(1_000_000 + seed)?;
        loop {
            let action = env.demonstration().expect("running");
            let Some(expected) = env.expected_cup_end(&action)? else {
                return Err(format!(
                    "seed {seed}: the demonstrator proposed a sweep it expects to lose the cup"
                )
                .into());
            };
            let step = env.step(&action)?;
            let cup = step.info.effect.object;
            let error = (cup.translation.vector.xy() - nalgebra::Vector2::from(expected)).norm();
            if step.info.execution_failure.is_some() {
                refused += 1;
            } else if step.info.off_table || step.info.toppled {
                toppled += usize::from(!step.info.off_table);
                lost.push(error);
                println!(
                    "seed {seed}: {}: cup ({:+.3}, {:+.3}) -> ({:+.3}, {:+.3}), expected ({:+.3}, {:+.3}), goal ({:+.3}, {:+.3}), action {action:+.2?}",
                    if step.info.off_table {
                        "off table"
                    } else {
                        "toppled"
                    },
                    obs[3],
                    obs[4],
                    cup.translation.x,
                    cup.translation.y,
                    expected[0],
                    expected[1],
                    obs[6],
                    obs[7],
                );
            } else {
                kept.push(error);
            }
            if step.terminated || step.truncated {
                break;
            }
            obs = step.observation;
        }
    }
    let quantiles = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            v.get(((v.len() as f64 - 1.0) * p).round() as usize)
                .copied()
        };
        format!(
            "{} steps, error p50 {:.3} p90 {:.3} max {:.3} m",
            v.len(),
            q(0.5).unwrap_or(f64::NAN),
            q(0.9).unwrap_or(f64::NAN),
            q(1.0).unwrap_or(f64::NAN)
        )
    };
    println!("cup kept on its table: {}", quantiles(&mut kept));
    println!(
        "cup lost (off the table or tipped over, {toppled} toppled): {}",
        quantiles(&mut lost)
    );
    println!("steps refused before any motion: {refused}");
    Ok(())
}
