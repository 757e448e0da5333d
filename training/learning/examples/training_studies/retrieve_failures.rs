//! Where a Retrieve policy parts from the demonstrator: runs `policy.onnx` over seeded
//! episodes (kinematic unless a mode is given) and prints, for the failed ones, every step's pull-frame bar pose
//! (`along`, `lateral`, `yaw`, the cup's distance to the goal) beside the policy's and the
//! demonstrator's actions, then the failures by kind:
//! `training_studies retrieve_failures <policy.onnx> [episodes] [shown] [kinematic|kinematic_in_reach|arm]`.

use orl_skill_envs::{Env, RetrieveConfig, RetrieveEnv};
use orl_training::{Actor, OnnxActor};

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let policy = std::path::PathBuf::from(args.next().ok_or("usage: <policy.onnx>")?);
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(200);
    let shown: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(10);
    let mode = args
        .next()
        .map(|m| m.parse::<orl_skill_envs::ExecutionMode>())
        .transpose()?
        .unwrap_or_default();
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/retrieve-released.toml"
    );
    let config = RetrieveConfig {
        mode,
        ..RetrieveConfig::default()
    };
    let mut env = RetrieveEnv::load(scenario, config)?;
    let mut actor = OnnxActor::load(&policy, env.observation_space(), env.action_space())?;
    let (mut success, mut off_table, mut truncated, mut printed) = (0, 0, 0, 0);
    let fmt = |v: &[f32]| {
        v.iter()
            .map(|x| format!("{x:+.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for seed in 0..episodes {
        let mut obs = env.reset(1_000_000 + seed)?;
        let mut lines = Vec::new();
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
            if step.terminated || step.truncated {
                if step.info.success {
                    success += 1;
                } else {
                    if step.info.off_table {
                        off_table += 1;
                    } else {
                        truncated += 1;
                    }
                    if printed < shown {
                        printed += 1;
                        let kind = if step.info.off_table {
                            "off table"
                        } else {
                            "truncated"
                        };
                        println!(
                            "seed {seed}: {kind}, cup at distance {:.3}",
                            step.observation[11]
                        );
                        lines.iter().for_each(|l| println!("{l}"));
                    }
                }
                break;
            }
            obs = step.observation;
        }
    }
    println!(
        "{episodes} episodes: success {success}, off table {off_table}, truncated {truncated}"
    );
    Ok(())
}
