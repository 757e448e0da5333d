//! SAC on Retrieve in the fast (kinematic) mode; writes the run folder and the policy ONNX.
//!
//! `cargo run --profile test -p orl-training --example training_studies -- train_retrieve <run-dir> [steps]
//! [envs] [off_table_penalty]` (or `[config.toml]` in place of steps: a `SacConfig`). Resumes
//! when `<run-dir>` holds a checkpoint.

use std::path::PathBuf;

use orl_skill_envs::{RetrieveConfig, RetrieveEnv, VecEnv};
use orl_training::export::ExportNames;
use orl_training::{RunDir, SacConfig, export_policy_onnx, read_config, train_sac};

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let run_dir = PathBuf::from(
        args.next()
            .ok_or("usage: train_retrieve <run-dir> [steps|config.toml] [envs]")?,
    );
    let config = match args.next() {
        Some(a) if a.ends_with(".toml") => read_config::<SacConfig>(a.as_ref())?,
        Some(a) => SacConfig {
            total_steps: a.parse()?,
            ..retrieve_defaults()
        },
        None => retrieve_defaults(),
    };
    let envs: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(2);
    let mut env_config = RetrieveConfig::default();
    if let Some(p) = args.next() {
        env_config.off_table_penalty = p.parse()?;
    }
    let scenario =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/retrieve-released.toml");
    let run = RunDir::create(&run_dir)?;
    let started = std::time::Instant::now();
    let out = train_sac(
        |seed| {
            let e = (0..envs)
                .map(|_| RetrieveEnv::load(&scenario, env_config.clone()))
                .collect::<Result<Vec<_>, _>>()?;
            VecEnv::new(e, seed)?.with_threads(envs)
        },
        &config,
        &run,
    )?;
    let policy = run_dir.join("policy.onnx");
    let observation_len = out.sac.observation_space().len();
    export_policy_onnx(
        out.sac.actor(),
        observation_len,
        &ExportNames::policy(),
        &policy,
    )?;
    let n = out.curve.len();
    let tail = &out.curve[n.saturating_sub(50)..];
    println!(
        "{} steps, {} episodes in {:.0} s; last {} episodes: success {:.2}, return {:.2}; alpha {:.3}; {}",
        config.total_steps,
        n,
        started.elapsed().as_secs_f64(),
        tail.len(),
        tail.iter().filter(|r| r.success).count() as f32 / tail.len().max(1) as f32,
        tail.iter().map(|r| r.episode_return).sum::<f32>() / tail.len().max(1) as f32,
        out.sac.alpha(),
        policy.display()
    );
    Ok(())
}

/// REFERENCE section 1: lr 3e-4, batch 50 to 100, buffer 1e6, tau 0.005, gamma 0.99,
/// alpha 0.1 auto, [256, 256].
fn retrieve_defaults() -> SacConfig {
    SacConfig {
        total_steps: 20_000,
        batch_size: 100,
        checkpoint_every: 1_000,
        ..SacConfig::default()
    }
}
