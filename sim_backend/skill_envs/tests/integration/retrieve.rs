//! Retrieve: rewards and termination on constructed slides, spaces, and both modes.

use crate::support;

use std::f64::consts::{FRAC_PI_2, PI};

use orl_skill_envs::{Env, EnvError, ExecutionMode, RetrieveConfig, RetrieveEnv};
use support::*;

fn env(mode: ExecutionMode) -> RetrieveEnv {
    RetrieveEnv::new(
        scenario("retrieve"),
        RetrieveConfig {
            mode,
            ..RetrieveConfig::default()
        },
    )
    .unwrap()
}

/// The action that slides the bar to world `(x, y)` and yaw.
fn world_action(env: &RetrieveEnv, x: f64, y: f64, yaw: f64) -> Vec<f32> {
    let frame = env.pull_frame().unwrap();
    let (along, lateral, rel) = frame.to_local(nalgebra::Vector2::new(x, y), yaw);
    // The bar looks the same turned half a turn.
    let rel = (rel + FRAC_PI_2).rem_euclid(PI) - FRAC_PI_2;
    let action = env.action_for(along, lateral, rel);
    // The mapping is exact inside the action space.
    let (xy, back) = env.bar_target(&action).unwrap();
    assert!(
        (xy[0] - x).abs() < 1e-5 && (xy[1] - y).abs() < 1e-5,
        "{xy:?}"
    );
    let turn = (back - yaw).rem_euclid(PI);
    assert!(turn < 1e-5 || PI - turn < 1e-5, "yaw {back} for {yaw}");
    action
}

/// The bar across the table just beyond the cup (at `cup_x`, 0.05), slid back to
/// `bar_x`: the cup ends 4 cm short of the bar, at the goal.
fn slide_back(mode: ExecutionMode, cup_x: f64, bar_x: f64) {
    let mut env = env(mode);
    let mut scene = scenario("retrieve").nominal();
    place(&mut scene, "cup", cup_x, 0.05, 0.0);
    place(&mut scene, "bar", cup_x + 0.065, 0.05, FRAC_PI_2);
    env.reset_to(scene, [bar_x - 0.04, 0.05]).unwrap();
    // The pull runs along -x: the bar square to it is a quarter turn from it.
    let action = world_action(&env, bar_x, 0.05, PI + FRAC_PI_2);
    let step = env.step(&action).unwrap();
    let cup = step.info.effect.object.translation.vector;
    let bar = step.info.effect.tool.unwrap().translation.vector;
    assert!(
        step.info.execution_failure.is_none(),
        "{:?}",
        step.info.execution_failure
    );
    assert!((bar.x - bar_x).abs() < 0.02, "bar at {bar}");
    assert!(step.info.success, "cup at {cup}, bar at {bar}");
    assert!(!step.info.off_table);
    assert_eq!(step.reward, 20.0);
    assert!(step.terminated && !step.truncated);
    // The observation carries the new poses and the goal.
    assert!((step.observation[3] - cup.x as f32).abs() < 1e-6);
    assert_eq!(step.observation[6], (bar_x - 0.04) as f32);
    assert!(matches!(env.step(&[0.0; 3]), Err(EnvError::NotRunning)));
}

#[test]
fn sliding_the_bar_back_brings_the_cup_to_the_goal() {
    // Out of reach (0.9 m) back to 0.56 m.
    slide_back(ExecutionMode::Kinematic, 0.9, 0.6);
}

#[test]
fn the_arm_grasps_the_bar_and_brings_the_cup_back_too() {
    // Top-down grasps of the bar reach about 0.7 m: a nearer cup, brought to 0.41 m.
    slide_back(ExecutionMode::Arm, 0.62, 0.45);
}

#[test]
fn within_reach_the_kinematic_bar_slides_as_the_arm_does() {
    slide_back(ExecutionMode::KinematicInReach, 0.62, 0.45);
}

#[test]
fn a_slide_beyond_the_arms_reach_is_refused_before_anything_moves() {
    // The bar behind a cup at 0.9 m lies 0.965 m out: no grasp of it is in reach.
    let mut env = env(ExecutionMode::KinematicInReach);
    let mut scene = scenario("retrieve").nominal();
    place(&mut scene, "cup", 0.9, 0.05, 0.0);
    place(&mut scene, "bar", 0.965, 0.05, FRAC_PI_2);
    env.reset_to(scene, [0.56, 0.05]).unwrap();
    let action = world_action(&env, 0.6, 0.05, PI + FRAC_PI_2);
    let step = env.step(&action).unwrap();
    let failure = step.info.execution_failure.as_deref().unwrap_or("none");
    assert!(failure.contains("out of the arm's reach"), "{failure}");
    assert!(step.truncated && !step.terminated && !step.info.success);
    let cup = step.info.effect.object.translation.vector;
    let bar = step.info.effect.tool.unwrap().translation.vector;
    assert!((cup.x - 0.9).abs() < 1e-3, "the cup stays: {cup}");
    assert!((bar.x - 0.965).abs() < 1e-3, "the bar stays: {bar}");
}

#[test]
fn sweeping_the_cup_over_the_side_is_off_table() {
    let mut env = env(ExecutionMode::Kinematic);
    let mut scene = scenario("retrieve").nominal();
    place(&mut scene, "cup", 0.6, 0.15, 0.0);
    place(&mut scene, "bar", 0.6, 0.08, 0.0);
    env.reset_to(scene, [0.5, 0.0]).unwrap();
    // To y = 0.4, past the table's side at y = 0.25.
    let action = world_action(&env, 0.6, 0.4, 0.0);
    let step = env.step(&action).unwrap();
    assert!(
        step.info.off_table,
        "cup at {}",
        step.info.effect.object.translation.vector
    );
    assert!(!step.info.success);
    assert_eq!(step.reward, -5.0);
    assert!(step.terminated);
}

#[test]
fn a_slide_that_misses_costs_one_and_the_episode_runs_to_the_step_limit() {
    let mut env = RetrieveEnv::new(
        scenario("retrieve"),
        RetrieveConfig {
            max_steps: 2,
            ..RetrieveConfig::default()
        },
    )
    .unwrap();
    let mut scene = scenario("retrieve").nominal();
    place(&mut scene, "cup", 0.9, 0.05, 0.0);
    place(&mut scene, "bar", 0.45, 0.0, 0.0);
    env.reset_to(scene, [0.5, 0.0]).unwrap();
    let away = world_action(&env, 0.45, -0.15, 0.0);
    let first = env.step(&away).unwrap();
    assert_eq!(first.reward, -1.0);
    assert!(!first.terminated && !first.truncated);
    let cup = first.info.effect.object.translation.vector;
    assert!((cup.x - 0.9).abs() < 1e-3, "the cup stays: {cup}");
    let second = env.step(&away).unwrap();
    assert!(second.truncated && !second.terminated);
}

#[test]
fn observations_lie_in_their_space_and_bad_actions_are_refused() {
    let mut env = env(ExecutionMode::Kinematic);
    assert_eq!(env.observation_space().shape, vec![12]);
    assert_eq!(env.action_space().shape, vec![3]);
    for seed in 0..20 {
        let obs = env.reset(seed).unwrap();
        assert!(
            env.observation_space().contains(&obs),
            "seed {seed}: {obs:?}"
        );
        // The cup starts out of reach; the goal is within the ring.
        assert!(obs[3] >= 0.75);
        let r = obs[6].hypot(obs[7]);
        assert!((0.35..=0.6).contains(&r), "goal radius {r}");
    }
    assert!(matches!(
        env.step(&[0.0, 0.0]),
        Err(EnvError::ActionLength {
            expected: 3,
            got: 2
        })
    ));
    assert!(matches!(
        env.step(&[0.0, 1.5, 0.0]),
        Err(EnvError::ActionOutOfBounds { index: 1, .. })
    ));
    assert!(matches!(
        env.step(&[f32::NAN, 0.0, 0.0]),
        Err(EnvError::ActionOutOfBounds { index: 0, .. })
    ));
    let step = env.step(&[0.3, -0.2, 0.5]).unwrap();
    assert!(env.observation_space().contains(&step.observation));
}

#[test]
fn the_demonstrator_brings_seeded_cups_back() {
    let mut env = env(ExecutionMode::Kinematic);
    let successes = demonstrator_successes(&mut env, 500..520);
    // 0.97 over 300 episodes (skill_envs/examples/env_studies/retrieve_expert.rs).
    assert!(successes >= 17, "{successes} of 20");
}

#[test]
fn within_reach_the_demonstrator_pulls_obliquely_where_the_square_pull_is_out_of_reach() {
    // A cup 0.78 m out: the square bar behind it (0.11 m farther) is beyond the 0.80 m
    // reach with any grasp, so the cup only comes back by oblique pulls.
    let mut env = env(ExecutionMode::KinematicInReach);
    let mut scene = scenario("retrieve").nominal();
    place(&mut scene, "cup", 0.78, 0.05, 0.0);
    place(&mut scene, "bar", 0.45, 0.0, 0.0);
    env.reset_to(scene, [0.45, -0.1]).unwrap();
    let mut oblique = 0;
    let step = loop {
        let frame = env.pull_frame().unwrap();
        let action = env.demonstration().unwrap();
        let (_, yaw) = env.bar_target(&action).unwrap();
        let square = (yaw - frame.yaw() - FRAC_PI_2).rem_euclid(PI);
        oblique += usize::from(square.min(PI - square) > 0.2);
        let step = env.step(&action).unwrap();
        assert!(
            step.info.execution_failure.is_none(),
            "{:?}",
            step.info.execution_failure
        );
        if step.terminated || step.truncated {
            break step;
        }
    };
    assert!(
        step.info.success,
        "cup at {}",
        step.info.effect.object.translation.vector
    );
    assert!(oblique >= 3, "{oblique} oblique slides");
}

#[test]
fn a_config_naming_a_missing_object_is_refused() {
    let err = RetrieveEnv::new(
        scenario("retrieve"),
        RetrieveConfig {
            object: "mug".into(),
            ..RetrieveConfig::default()
        },
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("mug"), "{err}");
}

/// The bar held at its near end beside a cup 0.75 m out, pointing away from the base, turned
/// a quarter about the hand: the grip stays where it was, the bar's far part comes round
/// behind the cup and carries it towards the base, in reach of the arm throughout, and the
/// simulated Panda does the same.
#[test]
fn a_bar_held_at_its_end_and_turned_about_the_hand_sweeps_the_cup_back() {
    for mode in [
        ExecutionMode::Kinematic,
        ExecutionMode::KinematicInReach,
        ExecutionMode::Arm,
    ] {
        let mut env = env(mode);
        let mut scene = scenario("retrieve").nominal();
        place(&mut scene, "cup", 0.75, 0.0, 0.0);
        // Grip 0.12 m from the centre: at x 0.62, 6 cm to the side of the cup's line.
        let grip = -0.12;
        place(&mut scene, "bar", 0.62 + 0.12, 0.07, 0.0);
        env.reset_to(scene, [0.5, 0.0]).unwrap();
        let yaw = -FRAC_PI_2;
        let target = [0.62, 0.07 - 0.12];
        let step = env.step_gripped(grip, target, yaw).unwrap();
        assert!(
            step.info.execution_failure.is_none(),
            "{mode:?}: {:?}",
            step.info.execution_failure
        );
        // A quarter turn at the bar's 1 rad/s takes over 1.5 s of simulated time.
        assert!(
            step.info.sim_time > 1.5,
            "{mode:?}: {} s",
            step.info.sim_time
        );
        let bar = step.info.effect.tool.unwrap();
        let held = bar * nalgebra::Translation3::new(grip, 0.0, 0.0);
        assert!(
            (held.translation.vector.xy() - nalgebra::Vector2::new(0.62, 0.07)).norm() < 0.01,
            "{mode:?}: the grip moved to {}",
            held.translation.vector
        );
        let cup = step.info.effect.object.translation.vector.xy();
        assert!(
            cup.norm() < 0.68 && !step.info.off_table,
            "{mode:?}: cup at {cup}"
        );
    }
}

/// The sweep grips the bar at whichever end the hand reaches: here the end its grip names
/// lies 0.85 m from the base, beyond the arm's reach, and the other end is taken (the bar
/// looks the same turned half a turn). With the arm the carry is a transit with the bar
/// in the hand, and the cup comes back in every mode.
#[test]
fn a_sweep_grips_the_bar_at_the_end_the_hand_reaches() {
    for mode in [
        ExecutionMode::Kinematic,
        ExecutionMode::KinematicInReach,
        ExecutionMode::Arm,
    ] {
        let mut env = RetrieveEnv::new(
            scenario("retrieve"),
            RetrieveConfig {
                mode,
                action: orl_skill_envs::RetrieveAction::Sweep,
                ..RetrieveConfig::default()
            },
        )
        .unwrap();
        let mut scene = scenario("retrieve").nominal();
        place(&mut scene, "cup", 0.85, 0.1, 0.0);
        place(&mut scene, "bar", 0.72, -0.12, PI);
        env.reset_to(scene, [0.5, 0.05]).unwrap();
        let grip = env.sweep_of(&[0.6, -0.6, 0.0]).unwrap().grip;
        let named_end = nalgebra::Vector2::new(0.72 - grip, -0.12).norm();
        assert!(named_end > 0.8, "the named end at {named_end} m");
        let step = env.step(&[0.6, -0.6, 0.0]).unwrap();
        assert!(
            step.info.execution_failure.is_none(),
            "{mode:?}: {:?}",
            step.info.execution_failure
        );
        let cup = step.info.effect.object.translation.vector.xy();
        assert!(
            cup.norm() < 0.75 && !step.info.off_table,
            "{mode:?}: cup at {cup}"
        );
    }
}

fn sweep_env(mode: ExecutionMode) -> RetrieveEnv {
    RetrieveEnv::new(
        scenario("retrieve"),
        RetrieveConfig {
            mode,
            action: orl_skill_envs::RetrieveAction::Sweep,
            ..RetrieveConfig::default()
        },
    )
    .unwrap()
}

/// A cup lying on its side at its goal is no success: what follows grasps it from above.
/// The episode ends as off the table does.
#[test]
fn a_toppled_cup_at_its_goal_fails_and_ends_the_episode() {
    let mut env = sweep_env(ExecutionMode::Kinematic);
    let mut scene = scenario("retrieve").nominal();
    place(&mut scene, "cup", 0.6, 0.1, 0.0);
    place(&mut scene, "bar", 0.45, -0.12, 0.0);
    let cup = scene.objects.iter_mut().find(|o| o.name == "cup").unwrap();
    let half_width = cup.shape.half_width();
    let lying = cup.shape.half_height() - half_width;
    cup.pose = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.6, 0.1, cup.pose.translation.z - lying),
        nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), FRAC_PI_2),
    );
    env.reset_to(scene, [0.6, 0.1]).unwrap();
    // A sweep that sets the bar down on the far side of the goal and turns it away.
    let step = env.step(&[-1.0, 1.0, -1.0]).unwrap();
    let cup = step.info.effect.object.translation.vector.xy();
    assert!(
        (cup - nalgebra::Vector2::new(0.6, 0.1)).norm() < 0.05,
        "the cup stays at its goal: {cup}"
    );
    assert!(step.info.toppled && !step.info.off_table);
    assert!(!step.info.success);
    assert!(step.terminated);
    assert_eq!(step.reward, -5.0);
}

/// The sweep demonstrator proposes the grid's sweep whose measured end is nearest the goal:
/// the cups go where it expects them to (within 3 cm in 9 steps of 10) and come back in 9
/// episodes of 10 in the kinematic mode (the arc it assumed before: 0.85, the cups 14 cm
/// from its expectation at the median).
#[test]
fn the_sweep_demonstrator_leaves_the_cup_where_it_expects_and_brings_it_back() {
    let mut env = sweep_env(ExecutionMode::Kinematic);
    let (mut successes, mut near, mut steps) = (0, 0, 0);
    let episodes = 30;
    for seed in 0..episodes {
        env.reset(2_000_000 + seed).unwrap();
        loop {
            let action = env.demonstration().expect("running");
            let expected = env
                .expected_cup_end(&action)
                .unwrap()
                .expect("the demonstrator keeps the cup on the bar");
            let step = env.step(&action).unwrap();
            let cup = step.info.effect.object.translation.vector.xy();
            steps += 1;
            near += usize::from((cup - nalgebra::Vector2::from(expected)).norm() < 0.03);
            if step.terminated || step.truncated {
                successes += usize::from(step.info.success);
                break;
            }
        }
    }
    assert!(
        successes * 10 >= episodes as usize * 9,
        "{successes} of {episodes}"
    );
    assert!(
        near * 10 >= steps * 9,
        "{near} of {steps} steps within 3 cm"
    );
}
