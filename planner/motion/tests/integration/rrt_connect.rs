//! RRT-Connect in the serving scene.

use orl_motion::{
    CollisionOptions, CollisionWorld, JointPath, PlanError, RrtOptions, rrt_connect,
    rrt_connect_with_stats, segment_samples,
};
use orl_robot_model::{HOME, JointVector, Panda};
use orl_scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn serving() -> CollisionWorld {
    let path = format!(
        "{}/../../scenarios/serving.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let scene = Scenario::load(path).unwrap().nominal();
    CollisionWorld::from_scene(&scene, &Panda::new(), &CollisionOptions::default()).unwrap()
}

fn random_free(world: &CollisionWorld, rng: &mut ChaCha8Rng) -> JointVector {
    let l = world.panda().limits().joints.clone();
    loop {
        let q = std::array::from_fn(|j| rng.random_range(l.position_min[j]..=l.position_max[j]));
        if world.is_free(&q) {
            return q;
        }
    }
}

/// Every configuration on the path, 0.005 rad apart, is free and within the limits.
fn assert_valid(world: &CollisionWorld, path: &JointPath, start: &JointVector, goal: &JointVector) {
    assert_eq!(path.start(), Some(start));
    assert_eq!(path.end(), Some(goal));
    for w in path.waypoints.windows(2) {
        for q in segment_samples(&w[0], &w[1], 0.005) {
            assert!(world.within_limits(&q), "{q:?} outside the limits");
            assert!(world.is_free(&q), "{q:?}: {:?}", world.contacts(&q));
        }
    }
}

#[test]
fn paths_between_random_free_configurations_are_free() {
    let world = serving();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut searched = 0;
    for i in 0..30 {
        let start = random_free(&world, &mut rng);
        let goal = random_free(&world, &mut rng);
        let opts = RrtOptions {
            seed: i,
            max_time: None,
            // Most random pairs see each other in this open scene: make half of the
            // queries grow trees.
            try_direct: i % 2 == 0,
            ..RrtOptions::default()
        };
        let (path, stats) = rrt_connect_with_stats(&world, &start, &goal, &opts).unwrap();
        assert_valid(&world, &path, &start, &goal);
        assert!(stats.length <= stats.raw_length + 1e-9, "{stats:?}");
        if stats.iterations > 0 {
            searched += 1;
        }
    }
    assert!(searched >= 15, "only {searched} queries grew trees");
}

#[test]
fn resampled_paths_keep_the_resolution() {
    let world = serving();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let start = random_free(&world, &mut rng);
    let goal = random_free(&world, &mut rng);
    let opts = RrtOptions {
        resample: Some(0.01),
        max_time: None,
        ..RrtOptions::default()
    };
    let path = rrt_connect(&world, &start, &goal, &opts).unwrap();
    assert!(path.max_step() <= 0.01 + 1e-12, "{}", path.max_step());
    assert_valid(&world, &path, &start, &goal);
}

#[test]
fn the_same_seed_gives_the_same_path() {
    let world = serving();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    // A query the direct segment does not solve, so the random stream matters.
    let (start, goal) = loop {
        let a = random_free(&world, &mut rng);
        let b = random_free(&world, &mut rng);
        if !world.segment_free(&a, &b, 0.03) {
            break (a, b);
        }
    };
    let opts = |seed| RrtOptions {
        seed,
        max_time: None,
        ..RrtOptions::default()
    };
    let first = rrt_connect(&world, &start, &goal, &opts(9)).unwrap();
    let again = rrt_connect(&world, &start, &goal, &opts(9)).unwrap();
    assert_eq!(first, again);
    let other = rrt_connect(&world, &start, &goal, &opts(10)).unwrap();
    assert_ne!(first, other);
}

#[test]
fn blocked_goal_and_bad_requests_are_reported() {
    let world = serving();
    // A goal with the hand in the low table.
    let panda = world.panda();
    let mut target = panda.tcp_pose(&HOME);
    target.translation.vector.x = 0.6;
    target.translation.vector.y = 0.2;
    target.translation.vector.z = 0.1;
    let goal = panda
        .inverse_kinematics(
            &target,
            &orl_robot_model::IkOptions {
                seed: Some(HOME),
                ..Default::default()
            },
        )
        .unwrap()[0];
    let err = rrt_connect(&world, &HOME, &goal, &RrtOptions::default()).unwrap_err();
    let PlanError::GoalInCollision { contacts } = &err else {
        panic!("{err}");
    };
    assert!(!contacts.is_empty());
    assert!(err.to_string().contains("`low_table`"), "{err}");
    let err = rrt_connect(&world, &goal, &HOME, &RrtOptions::default()).unwrap_err();
    assert!(matches!(err, PlanError::StartInCollision { .. }), "{err}");

    let mut outside = HOME;
    outside[3] = 0.5;
    let err = rrt_connect(&world, &HOME, &outside, &RrtOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            PlanError::OutOfLimits {
                which: "goal",
                joint: 4,
                ..
            }
        ),
        "{err}"
    );
    let bad = RrtOptions {
        edge_resolution: 0.0,
        ..RrtOptions::default()
    };
    assert!(matches!(
        rrt_connect(&world, &HOME, &HOME, &bad),
        Err(PlanError::InvalidOption {
            field: "edge_resolution",
            ..
        })
    ));
}

#[test]
fn an_exhausted_budget_is_reported() {
    let world = serving();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut exhausted = 0;
    for seed in 0..20 {
        let start = random_free(&world, &mut rng);
        let goal = random_free(&world, &mut rng);
        if world.segment_free(&start, &goal, 0.03) {
            continue;
        }
        let opts = RrtOptions {
            seed,
            max_iterations: 1,
            max_time: None,
            ..RrtOptions::default()
        };
        match rrt_connect(&world, &start, &goal, &opts) {
            Err(PlanError::NoPath {
                iterations,
                start_tree,
                goal_tree,
                ..
            }) => {
                assert_eq!(iterations, 1);
                assert!(start_tree >= 1 && goal_tree >= 1);
                exhausted += 1;
            }
            Ok(path) => assert_valid(&world, &path, &start, &goal),
            Err(other) => panic!("{other}"),
        }
    }
    assert!(exhausted > 0);
}

#[test]
fn path_check_finds_a_blocked_segment() {
    let world = serving();
    let panda = world.panda();
    // Two free configurations over the low table, and a waypoint with the fingers in the
    // plate between them.
    let at = |x: f64, y: f64, z: f64| {
        let mut target = panda.tcp_pose(&HOME);
        target.translation.vector = nalgebra::Vector3::new(x, y, z);
        panda
            .inverse_kinematics(
                &target,
                &orl_robot_model::IkOptions {
                    seed: Some(HOME),
                    ..Default::default()
                },
            )
            .unwrap()[0]
    };
    let a = at(0.55, -0.05, 0.4);
    let b = at(0.55, 0.1, 0.3);
    assert!(world.is_free(&a) && world.is_free(&b));
    let through_plate = at(0.55, 0.1, 0.16);
    assert!(!world.is_free(&through_plate));
    let blocked = JointPath::new(vec![a, through_plate, b]);
    assert!(!world.path_free(&blocked, 0.01));
    let path = rrt_connect(&world, &a, &b, &RrtOptions::default()).unwrap();
    assert!(world.path_free(&path, 0.005));
}
