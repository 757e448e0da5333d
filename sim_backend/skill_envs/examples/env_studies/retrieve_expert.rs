//! Success of the scripted Retrieve demonstrator over seeded episodes:
//! `cargo run --profile test -p orl-skill-envs --example env_studies -- retrieve_expert [episodes] [kinematic|kinematic_in_reach|arm]
//! [scenario.toml] [slide|sweep]` (default `scenarios/retrieve-released.toml`, slide): success
//! overall and by the cup's
//! distance from the base; with 10 episodes or fewer, every step is printed too. Within the
//! arm's reach (`kinematic_in_reach`, `arm`) the demonstrator turns to oblique pulls where
//! the square one is out of reach.

use orl_skill_envs::{Env, ExecutionMode, RetrieveConfig, RetrieveEnv};

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let mut config = RetrieveConfig::default();
    if let Some(mode) = args.next() {
        config.mode = mode.parse::<ExecutionMode>()?;
    }
    let scenario = args.next().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/retrieve-released.toml"
        )
        .into()
    });
    if let Some(action) = args.next() {
        config.action = match action.as_str() {
            "slide" => orl_skill_envs::RetrieveAction::Slide,
            "sweep" => orl_skill_envs::RetrieveAction::Sweep,
            other => return Err(format!("action `{other}`: expected slide or sweep").into()),
        };
    }
    let mut env = RetrieveEnv::load(&scenario, config)?;
    let (mut success, mut fell, mut steps, mut tipped) = (0, 0, 0, 0);
    // Success by the cup's starting distance from the base, m.
    let bands = [0.75, 0.8, 0.85, 0.9, 0.95, 1.15];
    let mut by_band = vec![(0usize, 0usize); bands.len() - 1];
    let started = std::time::Instant::now();
    for seed in 0..episodes {
        let mut obs = env.reset(1_000_000 + seed)?;
        let band = bands
            .windows(2)
            .position(|w| (w[0]..w[1]).contains(&f64::from(obs[3]).hypot(f64::from(obs[4]))));
        loop {
            let action = env.demonstration().expect("running");
            let step = env.step(&action)?;
            if episodes <= 10 {
                let r = |v: &[f32]| v.iter().map(|x| format!("{x:+.2}")).collect::<Vec<_>>();
                println!(
                    "seed {seed}: bar {:?} cup {:?} pull frame {:?} -> action {:?}: cup {:?}",
                    r(&obs[0..3]),
                    r(&obs[3..5]),
                    r(&obs[8..12]),
                    r(&action),
                    r(&step.observation[3..5])
                );
            }
            steps += 1;
            if step.terminated || step.truncated {
                success += usize::from(step.info.success);
                if let Some(b) = band {
                    by_band[b].0 += 1;
                    by_band[b].1 += usize::from(step.info.success);
                }
                fell += usize::from(step.info.off_table);
                tipped += usize::from(step.info.toppled);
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
        "{episodes} episodes: success {:.3}, off table {:.3}, toppled {:.3}, {:.2} steps/episode, {:.1} s",
        success as f64 / episodes as f64,
        fell as f64 / episodes as f64,
        tipped as f64 / episodes as f64,
        steps as f64 / episodes as f64,
        started.elapsed().as_secs_f64()
    );
    println!("cup distance from the base | episodes | success");
    for (w, (n, k)) in bands.windows(2).zip(&by_band) {
        let share = *k as f64 / (*n).max(1) as f64;
        println!("[{:.2}, {:.2}) | {n} | {share:.2}", w[0], w[1]);
    }
    Ok(())
}
