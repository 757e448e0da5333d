//! How many of the scenario's cups a straight bar held by the Panda can pull back at all:
//! for each drawn scene (cup, its size and friction, and goal as the environment draws
//! them), the bar is set down behind the cup at each of a grid of obliquities (the bar's
//! axis turned `psi` from square to the pull) and contact points along the bar, and pulled
//! 0.15 m along its own normal in [`ExecutionMode::KinematicInReach`]: the grasp must keep
//! within the arm's reach through approach, pull and retreat. A scene counts as pullable
//! when one of these first pulls brings the cup 3 cm nearer its goal without anything
//! leaving the table. An upper bound on any Retrieve policy with the arm (later pulls start
//! nearer), reported by the cup's distance from the base:
//! `cargo run --profile test -p orl-skill-envs --example env_studies -- retrieve_reach [scenes] [scenario.toml]`.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use orl_skill_envs::{Env, ExecutionMode, PullFrame, RetrieveConfig, RetrieveEnv};

/// Pull length, m.
const PULL: f64 = 0.15;
/// Progress towards the goal that counts as a pull, m.
const PROGRESS: f64 = 0.03;

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let scenes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(200);
    let path = args.next().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/retrieve-released.toml"
        )
        .into()
    });
    let scenario = orl_scenario::Scenario::load(&path)?;
    let config = RetrieveConfig {
        mode: ExecutionMode::KinematicInReach,
        ..RetrieveConfig::default()
    };
    let mut env = RetrieveEnv::new(scenario, config.clone())?;
    // Squarest first: the pull then drags the cup most directly at its goal.
    let psis: Vec<f64> = [0, -1, 1, -2, 2, -3, 3, -4, 4]
        .iter()
        .map(|&k| f64::from(k) * 15f64.to_radians())
        .collect();
    let contacts = [-0.1, -0.05, 0.0, 0.05, 0.1];
    // Cup distance bands from the base, m.
    let bands = [0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.15];
    let mut counts = vec![(0usize, 0usize); bands.len() - 1];
    let mut best_psi = vec![0usize; psis.len()];
    for seed in 0..scenes {
        // The scene and goal the environment draws for the seed, and its pull frame.
        let observation = env.reset(1_000_000 + seed)?;
        let scene = env.scene().ok_or("no scene after a reset")?.clone();
        let goal = [f64::from(observation[6]), f64::from(observation[7])];
        let frame: PullFrame = env.pull_frame()?;
        let cup = scene.object(&config.object).ok_or("no cup")?;
        let cup_xy = cup.pose.translation.vector.xy();
        let behind = cup.shape.footprint_radius() + 0.02 + 0.01;
        let mut pulled = None;
        'search: for (i, &psi) in psis.iter().enumerate() {
            // The bar's axis (along, lateral) in the frame, turned psi from square (n).
            let axis = Vector2::new(psi.sin(), psi.cos());
            // Its normal towards the goal.
            let normal = Vector2::new(psi.cos(), -psi.sin());
            let yaw = FRAC_PI_2 - psi;
            for &c in &contacts {
                // The bar's line passes `behind` from the cup's centre.
                let centre = -normal * behind + axis * c;
                let (world, world_yaw) = frame.to_world(centre.x, centre.y, yaw);
                let mut trial = scene.clone();
                let bar = trial
                    .objects
                    .iter_mut()
                    .find(|o| o.name == config.tool)
                    .ok_or("no bar")?;
                bar.pose = Isometry3::from_parts(
                    Translation3::new(world.x, world.y, bar.pose.translation.z),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), world_yaw),
                );
                env.reset_to(trial, goal)?;
                let start = (cup_xy - Vector2::from(goal)).norm();
                let end = centre + normal * PULL;
                let rel = (yaw + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
                let step = env.step(&env.action_for(end.x, end.y, rel))?;
                let moved = step.info.effect.object.translation.vector.xy();
                let progress = start - (moved - Vector2::from(goal)).norm();
                if step.info.execution_failure.is_none()
                    && !step.info.off_table
                    && progress >= PROGRESS
                {
                    pulled = Some(i);
                    break 'search;
                }
            }
        }
        let distance = cup_xy.norm();
        if let Some(band) = bands
            .windows(2)
            .position(|w| (w[0]..w[1]).contains(&distance))
        {
            counts[band].0 += 1;
            counts[band].1 += usize::from(pulled.is_some());
        }
        if let Some(i) = pulled {
            best_psi[i] += 1;
        }
    }
    println!("cup distance from the base | scenes | a first pull in reach");
    let (mut total, mut ok) = (0, 0);
    for (w, (n, k)) in bands.windows(2).zip(&counts) {
        total += n;
        ok += k;
        let share = if *n > 0 {
            format!("{:.2}", *k as f64 / *n as f64)
        } else {
            "n/a".into()
        };
        println!("[{:.2}, {:.2}) | {n} | {share}", w[0], w[1]);
    }
    println!("all | {total} | {:.3}", ok as f64 / total.max(1) as f64);
    let first: Vec<String> = psis
        .iter()
        .zip(&best_psi)
        .map(|(p, n)| format!("{:.0} deg: {n}", p.to_degrees()))
        .collect();
    println!("squarest obliquity that pulled: {}", first.join(", "));
    Ok(())
}
