//! Deterministic success of every checkpoint of a Retrieve SAC run:
//! `training_studies eval_retrieve_checkpoint <run-dir> <config.toml> [episodes] [seed]`.

use std::path::PathBuf;

use orl_skill_envs::{Env, ExecutionMode, RetrieveConfig, RetrieveEnv};
use orl_training::select::load_checkpoint;
use orl_training::{RunDir, SacActor, SacConfig, evaluate, read_config};

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let run = RunDir::create(PathBuf::from(args.next().ok_or("run dir")?))?;
    let config: SacConfig = read_config(args.next().ok_or("config")?.as_ref())?;
    let episodes: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(200);
    let seed: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(7);
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/retrieve-released.toml"
    );
    let env = RetrieveEnv::load(scenario, RetrieveConfig::default())?;
    let action = env.action_space().clone();
    for (steps, dir) in run.checkpoints()? {
        let sac = load_checkpoint(&config, env.observation_space(), 3, &dir)?;
        let (report, _) = evaluate(episodes, 2, seed, ExecutionMode::Kinematic, || {
            Ok((
                RetrieveEnv::load(scenario, RetrieveConfig::default())?,
                SacActor::new(&sac, &action),
            ))
        })?;
        println!(
            "checkpoint {steps}: success {:.3} off table {:.3}",
            report.success_rate, report.off_table_rate
        );
    }
    Ok(())
}
