//! Straight-line TCP motions in the pick-place scene.

use nalgebra::{Point3, Translation3, Vector3};
use orl_motion::{
    Body, CartesianError, CartesianOptions, CollisionOptions, CollisionWorld, JointPath, LineFrame,
    approach_line, cartesian_line, segment_samples,
};
use orl_robot_model::{HOME, IkOptions, JointVector, Panda};
use orl_scenario::Scenario;

fn pick_place(excluded: &[&str]) -> CollisionWorld {
    let path = format!(
        "{}/../../scenarios/pick-place.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let scene = Scenario::load(path).unwrap().nominal();
    let options = CollisionOptions {
        excluded: excluded.iter().map(|s| s.to_string()).collect(),
        ..CollisionOptions::default()
    };
    CollisionWorld::from_scene(&scene, &Panda::new(), &options).unwrap()
}

fn tcp_at(panda: &Panda, p: Vector3<f64>) -> JointVector {
    let mut target = panda.tcp_pose(&HOME);
    target.translation = Translation3::from(p);
    panda
        .inverse_kinematics(
            &target,
            &IkOptions {
                seed: Some(HOME),
                ..IkOptions::default()
            },
        )
        .unwrap()[0]
}

/// Largest distance of the TCP from the segment `a`-`b`, over the path sampled 0.005 rad
/// apart.
fn deviation(world: &CollisionWorld, path: &JointPath, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let axis = (b - a).normalize();
    let mut worst: f64 = 0.0;
    for w in path.waypoints.windows(2) {
        for q in segment_samples(&w[0], &w[1], 0.005).chain([w[0]]) {
            let p = Point3::from(world.tcp_pose(&q).translation.vector);
            let along = (p - a).dot(&axis).clamp(0.0, (b - a).norm());
            worst = worst.max((p - (a + axis * along)).norm());
        }
    }
    worst
}

#[test]
fn approach_to_the_cup_tracks_the_line() {
    let world = pick_place(&["cup"]);
    let panda = world.panda().clone();
    let cup = Vector3::new(0.55, 0.1, 0.18);
    let grasp = tcp_at(&panda, cup);
    // 0.1 m along the approach axis (TCP z, pointing down here).
    let path = approach_line(
        &world,
        &grasp,
        &Vector3::new(0.0, 0.0, 0.1),
        LineFrame::Tcp,
        &CartesianOptions::default(),
    )
    .unwrap();
    assert_eq!(path.end(), Some(&grasp));
    let start = Point3::from(world.tcp_pose(path.start().unwrap()).translation.vector);
    let end = Point3::from(cup);
    assert!(
        (start - Point3::new(0.55, 0.1, 0.28)).norm() < 1e-4,
        "{start}"
    );
    assert!(deviation(&world, &path, &start, &end) < 1e-3);
    // 0.1 m in 5 mm steps.
    assert_eq!(path.len(), 21);
    assert!(path.max_step() < 0.1);
    let rotation = world.tcp_pose(&grasp).rotation;
    for q in &path.waypoints {
        assert!(world.tcp_pose(q).rotation.angle_to(&rotation) < 1e-3);
        assert!(world.is_valid(q));
    }
}

#[test]
fn lift_with_the_cup_in_hand() {
    let mut world = pick_place(&[]);
    let panda = world.panda().clone();
    let grasp = tcp_at(&panda, Vector3::new(0.55, 0.1, 0.18));
    // The resting zone must outlast the margin (0.01) on the way up.
    world.grasp("cup", &grasp, Some("low_table"), 0.02).unwrap();
    let path = cartesian_line(
        &world,
        &grasp,
        &Vector3::new(0.0, 0.0, 0.1),
        LineFrame::World,
        &CartesianOptions::default(),
    )
    .unwrap();
    let top = world.held_object_pose(path.end().unwrap()).unwrap();
    assert!((top.translation.vector - Vector3::new(0.55, 0.1, 0.28)).norm() < 1e-4);
    let a = Point3::new(0.55, 0.1, 0.18);
    let b = Point3::new(0.55, 0.1, 0.28);
    assert!(deviation(&world, &path, &a, &b) < 1e-3);
    // Pushing down instead drives the cup into the table.
    let err = cartesian_line(
        &world,
        &grasp,
        &Vector3::new(0.0, 0.0, -0.05),
        LineFrame::World,
        &CartesianOptions::default(),
    )
    .unwrap_err();
    let CartesianError::Collision { contacts, waypoint } = &err else {
        panic!("{err}");
    };
    assert!(
        *waypoint >= 2,
        "the resting zone allows the first millimetres"
    );
    // The fingertips (0.01 m past the TCP) meet the margin before the cup leaves its
    // resting zone.
    assert!(!contacts.is_empty());
    assert!(
        contacts
            .iter()
            .all(|c| c.second == Body::Obstacle("low_table".into())),
        "{contacts:?}"
    );
}

#[test]
fn lines_into_the_table_or_out_of_reach_fail() {
    let world = pick_place(&["cup"]);
    let panda = world.panda().clone();
    let above = tcp_at(&panda, Vector3::new(0.5, -0.1, 0.3));
    let err = cartesian_line(
        &world,
        &above,
        &Vector3::new(0.0, 0.0, -0.25),
        LineFrame::World,
        &CartesianOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&err, CartesianError::Collision { contacts, .. }
            if contacts.iter().any(|c| c.second == Body::Obstacle("low_table".into()))),
        "{err}"
    );
    // Kinematics alone reach the table top.
    let no_collisions = CartesianOptions {
        check_collisions: false,
        ..CartesianOptions::default()
    };
    assert!(
        cartesian_line(
            &world,
            &above,
            &Vector3::new(0.0, 0.0, -0.14),
            LineFrame::World,
            &no_collisions
        )
        .is_ok()
    );
    // Far beyond the arm's reach.
    let err = cartesian_line(
        &world,
        &above,
        &Vector3::new(1.5, 0.0, 0.0),
        LineFrame::World,
        &CartesianOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            CartesianError::Unreachable { .. } | CartesianError::Discontinuity { .. }
        ),
        "{err}"
    );
    let bad = CartesianOptions {
        step: 0.0,
        ..CartesianOptions::default()
    };
    assert!(matches!(
        cartesian_line(&world, &above, &Vector3::z(), LineFrame::World, &bad),
        Err(CartesianError::InvalidOption { field: "step", .. })
    ));
}
