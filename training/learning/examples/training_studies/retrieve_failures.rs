//! Where a Retrieve policy fails: runs `policy.onnx` over seeded episodes (kinematic unless a
//! mode is given) and prints, for the first `shown` failed ones, every step's pull-frame bar
//! pose (`along`, `lateral`, `yaw`, the cup's distance to the goal) beside the policy's and
//! the demonstrator's actions; then success by the cup's starting distance from the base and
//! the failures by cause:
//! `training_studies retrieve_failures <policy.onnx> [episodes] [shown]
//! [kinematic|kinematic_in_reach|arm] [scenario.toml] [slide|sweep]` (default
//! `scenarios/retrieve-released.toml`, slide).

use orl_skill_envs::{Env, RetrieveAction, RetrieveConfig, RetrieveEnv};
use orl_training::evaluate::EpisodeResult;
use orl_training::{Actor, FailureCauses, OnnxActor};

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let policy = std::path::PathBuf::from(args.next().ok_or("usage: <policy.onnx>")?);
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(200);
    let shown: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(10);
    let mode = args
        .next()
        .map(|m| m.parse::<orl_skill_envs::ExecutionMode>())
        .transpose()?
        .unwrap_or_default();
    let scenario = args.next().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/retrieve-released.toml"
        )
        .into()
    });
    let action = match args.next().as_deref() {
        None | Some("slide") => RetrieveAction::Slide,
        Some("sweep") => RetrieveAction::Sweep,
        Some(other) => return Err(format!("action `{other}`: expected slide or sweep").into()),
    };
    let config = RetrieveConfig {
        mode,
        action,
        ..RetrieveConfig::default()
    };
    let mut env = RetrieveEnv::load(&scenario, config)?;
    let mut actor = OnnxActor::load(&policy, env.observation_space(), env.action_space())?;
    let mut results = Vec::new();
    // Episodes and successes by the cup's starting distance from the base, m.
    let bands = [0.0, 0.8, 0.85, 0.9, 0.95, 1.0, 1.25];
    let mut by_band = vec![(0usize, 0usize); bands.len() - 1];
    let mut printed = 0;
    let fmt = |v: &[f32]| {
        v.iter()
            .map(|x| format!("{x:+.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for seed in 0..episodes {
        let mut obs = env.reset(1_000_000 + seed)?;
        let distance = f64::from(obs[3]).hypot(f64::from(obs[4]));
        let band = bands
            .windows(2)
            .position(|w| (w[0]..w[1]).contains(&distance));
        let mut lines = Vec::new();
        let mut episode_return = 0.0;
        loop {
            let demo = env.demonstration().expect("running");
            let action = actor.act(&obs)?;
            lines.push(format!(
                "  pull [{}]  policy [{}]  demo [{}]",
                fmt(&obs[8..12]),
                fmt(&action),
                fmt(&demo)
            ));
            let step = env.step(&action)?;
            episode_return += step.reward;
            if step.terminated || step.truncated {
                if let Some(b) = band {
                    by_band[b].0 += 1;
                    by_band[b].1 += usize::from(step.info.success);
                }
                if !step.info.success && printed < shown {
                    printed += 1;
                    println!(
                        "seed {seed}: cup from {distance:.3} m, at {:.3} m from its goal, off table {}, toppled {}, {:?}",
                        step.observation[11],
                        step.info.off_table,
                        step.info.toppled,
                        step.info.execution_failure
                    );
                    lines.iter().for_each(|l| println!("{l}"));
                }
                results.push(EpisodeResult::ended_by(step, episode_return));
                break;
            }
            obs = step.observation;
        }
    }
    let successes = results.iter().filter(|r| r.success).count();
    println!(
        "{episodes} episodes ({mode:?}): success {successes} ({:.3})",
        successes as f64 / episodes as f64
    );
    println!("cup's distance from the base | episodes | success");
    for (w, (n, k)) in bands.windows(2).zip(&by_band) {
        let share = *k as f64 / (*n).max(1) as f64;
        println!("[{:.2}, {:.2}) | {n} | {share:.3}", w[0], w[1]);
    }
    println!("failures: {}", FailureCauses::of(&results).summary());
    Ok(())
}
