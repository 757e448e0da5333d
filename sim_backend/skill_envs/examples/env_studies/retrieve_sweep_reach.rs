//! How many of a scenario's cups a straight bar held by the Panda at one end can sweep back
//! into reach: the other way to use the bar than `retrieve_reach`'s pulls. For each drawn
//! scene the bar is set down beside the cup, pointing away from the robot base, its far part
//! past the cup, and held by its near end (a top grasp 0.12 m from its centre); then the hand
//! turns it about the grip, so that its far part comes round behind the cup and carries it
//! towards the base along an arc. All in [`ExecutionMode::KinematicInReach`]: the grasp must
//! keep within the arm's reach from the approach at the set-down pose through the turn and
//! the retreat. A scene counts when one sweep of a small grid (side, grip short of the cup,
//! lateral gap, turn) leaves the cup within `--within` of the base, nothing off its table.
//! Reported by the cup's distance from the base, beside the pulls' bound:
//! `cargo run --profile test -p orl-skill-envs --example env_studies -- retrieve_sweep_reach [scenes]
//! [scenario.toml] [within] [kinematic_in_reach|arm] [object]`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use orl_skill_envs::{Env, ExecutionMode, RetrieveConfig, RetrieveEnv};

/// The grip's offset from the bar's centre, towards its near end, m (the end grasp of
/// `orl_grasps` on the 0.3 m bar).
const GRIP: f64 = -0.12;
/// Gap between the bar's side and the cup's footprint when set down, m.
const GAPS: [f64; 2] = [0.01, 0.04];
/// How far short of the cup (towards the base) the grip is set down, m.
const SHORT_OF: [f64; 4] = [0.15, 0.10, 0.20, 0.05];
/// The turn of the sweep, degrees (under a half turn: the hand turns the shorter way).
const TURNS: [f64; 3] = [120.0, 90.0, 150.0];

pub fn main(mut args: impl Iterator<Item = String>) -> Result<(), Box<dyn std::error::Error>> {
    let scenes: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(200);
    let path = args.next().unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/retrieve-released.toml"
        )
        .into()
    });
    let within: f64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(0.6);
    let mode: ExecutionMode = args
        .next()
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(ExecutionMode::KinematicInReach);
    let object = args.next().unwrap_or_else(|| "cup".into());
    let scenario = orl_scenario::Scenario::load(&path)?;
    let config = RetrieveConfig {
        mode,
        object,
        ..RetrieveConfig::default()
    };
    let mut env = RetrieveEnv::new(scenario, config.clone())?;
    let bands = [0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.15];
    let mut counts = vec![(0usize, 0usize); bands.len() - 1];
    let (mut refused, mut tried) = (0usize, 0usize);
    let mut winners: std::collections::BTreeMap<String, usize> = Default::default();
    for seed in 0..scenes {
        let observation = env.reset(1_000_000 + seed)?;
        let scene = env.scene().ok_or("no scene after a reset")?.clone();
        let goal = [f64::from(observation[6]), f64::from(observation[7])];
        let cup = scene.object(&config.object).ok_or("no cup")?;
        let bar = scene.object(&config.tool).ok_or("no bar")?;
        let bar_half_width = match bar.shape {
            orl_scenario::Shape::Cuboid { half_extents } => half_extents.y,
            orl_scenario::Shape::Cylinder { radius, .. } => radius,
        };
        let c = cup.pose.translation.vector.xy();
        let distance = c.norm();
        // Away from the base, and across it (counter-clockwise).
        let out = c / distance;
        let across = Vector2::new(-out.y, out.x);
        let out_yaw = out.y.atan2(out.x);
        let mut swept = None;
        'search: for side in [1.0, -1.0] {
            for &short in &SHORT_OF {
                for &gap in &GAPS {
                    let lateral = cup.shape.footprint_radius() + bar_half_width + gap;
                    let grip = c - out * short + across * (side * lateral);
                    // The bar points out along `out`, held at its near end.
                    let centre = grip - out * GRIP;
                    let mut trial = scene.clone();
                    let b = trial
                        .objects
                        .iter_mut()
                        .find(|o| o.name == config.tool)
                        .ok_or("no bar")?;
                    b.pose = Isometry3::from_parts(
                        Translation3::new(centre.x, centre.y, b.pose.translation.z),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), out_yaw),
                    );
                    for &turn in &TURNS {
                        env.reset_to(trial.clone(), goal)?;
                        tried += 1;
                        // Turning the far part towards the cup: clockwise on the +across side.
                        let yaw = out_yaw - side * turn.to_radians();
                        let axis = Vector2::new(yaw.cos(), yaw.sin());
                        let target = grip - axis * GRIP;
                        let step = env.step_gripped(GRIP, [target.x, target.y], yaw)?;
                        if let Some(why) = &step.info.execution_failure {
                            refused += 1;
                            if mode == ExecutionMode::Arm {
                                eprintln!("seed {seed}: {why}");
                            }
                            continue;
                        }
                        let moved = step.info.effect.object.translation.vector.xy().norm();
                        if !step.info.off_table && moved <= within {
                            swept = Some(format!(
                                "side {side:+}, {short} m short, gap {gap}, {turn} deg"
                            ));
                            break 'search;
                        }
                    }
                }
            }
        }
        if let Some(band) = bands
            .windows(2)
            .position(|w| (w[0]..w[1]).contains(&distance))
        {
            counts[band].0 += 1;
            counts[band].1 += usize::from(swept.is_some());
        }
        if let Some(w) = swept {
            *winners.entry(w).or_default() += 1;
        }
    }
    println!(
        "{path} ({mode:?}, `{}`): one sweep leaves it within {within} m of the base",
        config.object
    );
    println!("cup distance from the base | scenes | swept into reach");
    let (mut total, mut ok) = (0, 0);
    for (w, (n, k)) in bands.windows(2).zip(&counts) {
        if *n == 0 {
            continue;
        }
        total += n;
        ok += k;
        println!(
            "[{:.2}, {:.2}) | {n} | {:.2}",
            w[0],
            w[1],
            *k as f64 / *n as f64
        );
    }
    println!("all | {total} | {:.3}", ok as f64 / total.max(1) as f64);
    println!("sweeps tried {tried}, refused or failed before the end {refused}");
    let mut firsts: Vec<(usize, String)> = winners.into_iter().map(|(k, v)| (v, k)).collect();
    firsts.sort_by(|a, b| b.cmp(a));
    for (n, w) in firsts.iter().take(8) {
        println!("  {n} scenes first swept by: {w}");
    }
    Ok(())
}
