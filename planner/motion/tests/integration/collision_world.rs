//! The collision world against the scenarios of the repository and hand-built cases.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use orl_motion::{
    Body, CollisionOptions, CollisionShape, CollisionWorld, FLOOR, HeldObject, WorldError,
};
use orl_robot_model::{HOME, IkOptions, JointVector, LinkId, Panda};
use orl_scenario::{Scenario, SceneInstance};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn scene(name: &str) -> SceneInstance {
    let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::load(path).unwrap().nominal()
}

fn world(name: &str) -> CollisionWorld {
    CollisionWorld::from_scene(&scene(name), &Panda::new(), &CollisionOptions::default()).unwrap()
}

/// A configuration with the TCP at (x, y, z) in the home orientation (fingers down).
fn tcp_at(panda: &Panda, x: f64, y: f64, z: f64) -> JointVector {
    let mut target = panda.tcp_pose(&HOME);
    target.translation = Translation3::new(x, y, z);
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

fn random_q(rng: &mut ChaCha8Rng, panda: &Panda) -> JointVector {
    let l = &panda.limits().joints;
    std::array::from_fn(|j| rng.random_range(l.position_min[j]..=l.position_max[j]))
}

#[test]
fn home_is_free_in_every_scenario() {
    let dir = format!("{}/../../scenarios", env!("CARGO_MANIFEST_DIR"));
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let scene = Scenario::load(&path).unwrap().nominal();
            let world =
                CollisionWorld::from_scene(&scene, &Panda::new(), &CollisionOptions::default())
                    .unwrap();
            assert!(
                world.is_free(&scene.robot.home),
                "{}: {:?}",
                path.display(),
                world.contacts(&scene.robot.home)
            );
            // Every table, object and calibration target is an obstacle, and the floor.
            assert_eq!(
                world.obstacles().len(),
                scene.tables.len() + scene.objects.len() + scene.targets.len() + 1
            );
            checked += 1;
        }
    }
    assert!(checked >= 5, "only {checked} scenarios found");
}

#[test]
fn hand_pushed_into_the_low_table_collides() {
    let panda = Panda::new();
    let world = world("pick-place");
    // Low table top at z = 0.15; the fingertips reach about 0.01 m past the TCP.
    let into = tcp_at(&panda, 0.6, -0.1, 0.12);
    assert!(!world.is_free(&into));
    let contacts = world.contacts(&into);
    assert!(
        contacts
            .iter()
            .any(|c| c.first == Body::Robot(LinkId::LeftFinger)
                && c.second == Body::Obstacle("low_table".into())),
        "{contacts:?}"
    );
    assert!(world.clearance(&into).unwrap().distance < 0.0);
    let above = tcp_at(&panda, 0.6, -0.1, 0.3);
    assert!(world.is_free(&above), "{:?}", world.contacts(&above));
    let clearance = world.clearance(&above).unwrap();
    assert!(clearance.distance > 0.05, "{clearance:?}");
}

#[test]
fn margin_decides_near_contacts() {
    let panda = Panda::new();
    let mut world = world("pick-place");
    world.set_margin(0.0).unwrap();
    let q = tcp_at(&panda, 0.6, -0.1, 0.19);
    let gap = world.clearance(&q).unwrap();
    assert_eq!(gap.second, Body::Obstacle("low_table".into()));
    assert!(gap.distance > 0.005 && gap.distance < 0.05, "{gap:?}");
    world.set_margin(gap.distance - 1e-4).unwrap();
    assert!(world.is_free(&q));
    world.set_margin(gap.distance + 1e-4).unwrap();
    assert!(!world.is_free(&q));
    assert!(matches!(
        world.set_margin(-0.01),
        Err(WorldError::Invalid {
            field: "margin",
            ..
        })
    ));
}

#[test]
fn self_collision_agrees_with_the_robot_model() {
    let panda = Panda::new();
    let options = CollisionOptions {
        floor_z: None,
        finger: Some(0.02),
        ..CollisionOptions::default()
    };
    let world = CollisionWorld::new(panda.clone(), Isometry3::identity(), &options).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut colliding = 0;
    for _ in 0..2000 {
        let q = random_q(&mut rng, &panda);
        let expected = panda.in_self_collision(&q, 0.02);
        assert_eq!(world.is_free(&q), !expected, "{q:?}");
        if expected {
            colliding += 1;
            assert!(
                world
                    .contacts(&q)
                    .iter()
                    .all(|c| matches!((&c.first, &c.second), (Body::Robot(_), Body::Robot(_))))
            );
        }
    }
    assert!(colliding > 20, "only {colliding} self-collisions sampled");
}

#[test]
fn clearance_matches_brute_force_over_the_model_spheres() {
    let panda = Panda::new();
    let world = world("serving");
    let model = panda.sphere_model();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let q = random_q(&mut rng, &panda);
        let placed = model.world_spheres(&panda.link_poses(&q), world.finger(), &panda);
        let mut best = f64::INFINITY;
        for o in world.obstacles() {
            for s in &placed {
                if o.name() == FLOOR && s.link == LinkId::Link0 {
                    continue;
                }
                let local = o.pose().inverse_transform_point(&Point3::from(s.center));
                best = best.min(o.shape().signed_distance(&local) - s.radius);
            }
        }
        let found = world.clearance(&q).unwrap().distance;
        assert!((found - best).abs() < 1e-9, "{q:?}: {found} vs {best}");
        // The boolean check agrees with the clearance where self-collision is absent.
        if !panda.in_self_collision(&q, world.finger()) && (best - world.margin()).abs() > 1e-9 {
            assert_eq!(world.is_free(&q), best >= world.margin(), "{q:?}");
        }
    }
}

#[test]
fn held_cup_collides_with_the_table_when_lowered() {
    let panda = Panda::new();
    let mut world = world("pick-place");
    world.remove_obstacle("cup").unwrap();
    // Cup (half extents 0.02, 0.02, 0.03) held with its centre 0.04 past the TCP along the
    // approach axis, which points down in the home orientation.
    let cup = CollisionShape::cuboid(Vector3::new(0.02, 0.02, 0.03)).unwrap();
    let held = HeldObject::new("cup", cup, Isometry3::translation(0.0, 0.0, 0.04));
    // Cup bottom at TCP z - 0.07: 0.005 into the table top (0.15) ...
    let lowered = tcp_at(&panda, 0.6, -0.1, 0.215);
    // ... and 0.03 above it.
    let raised = tcp_at(&panda, 0.6, -0.1, 0.25);
    assert!(world.is_free(&lowered), "{:?}", world.contacts(&lowered));
    world.attach(held.clone()).unwrap();
    let pose = world.held_object_pose(&lowered).unwrap();
    assert!((pose.translation.z - 0.175).abs() < 1e-6, "{pose:?}");
    assert!(!world.is_free(&lowered));
    assert_eq!(
        world.contacts(&lowered),
        vec![orl_motion::Contact {
            first: Body::Held("cup".into()),
            second: Body::Obstacle("low_table".into()),
        }]
    );
    let gap = world.clearance(&lowered).unwrap();
    assert!((gap.distance + 0.005).abs() < 1e-5, "{gap:?}");
    assert!(world.is_free(&raised), "{:?}", world.contacts(&raised));
    // Resting on the table is allowed near the resting pose only.
    let resting =
        held.with_resting_contact("low_table", Point3::from(pose.translation.vector), 0.01);
    world.attach(resting).unwrap();
    assert!(world.is_free(&lowered));
    let beside = tcp_at(&panda, 0.65, -0.1, 0.215);
    assert!(!world.is_free(&beside));
    assert!(world.detach().is_some());
    assert!(world.is_free(&beside));
}

#[test]
fn grasp_takes_the_object_out_of_the_obstacles() {
    let panda = Panda::new();
    let mut world = world("pick-place");
    let cup = world.obstacle("cup").unwrap().pose().translation.vector;
    // Grasp the cup at its centre from above.
    let q = tcp_at(&panda, cup.x, cup.y, cup.z);
    assert!(!world.is_free(&q), "the fingers reach into the cup");
    world.grasp("cup", &q, Some("low_table"), 0.02).unwrap();
    assert!(world.obstacle("cup").is_none());
    assert!(world.is_free(&q), "{:?}", world.contacts(&q));
    let pose = world.held_object_pose(&q).unwrap();
    assert!((pose.translation.vector - cup).norm() < 1e-9);
    // Pressed 0.03 further down, the cup is beyond its resting zone and hits the table.
    let pressed = tcp_at(&panda, cup.x, cup.y, cup.z - 0.03);
    assert!(
        world.contacts(&pressed).contains(&orl_motion::Contact {
            first: Body::Held("cup".into()),
            second: Body::Obstacle("low_table".into()),
        }),
        "{:?}",
        world.contacts(&pressed)
    );
}

#[test]
fn excluded_moved_and_hull_obstacles() {
    let panda = Panda::new();
    let scene = scene("serving");
    let options = CollisionOptions {
        excluded: vec!["cup".into(), "bar".into()],
        ..CollisionOptions::default()
    };
    let mut world = CollisionWorld::from_scene(&scene, &panda, &options).unwrap();
    assert!(world.obstacle("cup").is_none() && world.obstacle("bar").is_none());
    assert!(world.obstacle("plate").is_some());
    let bad = CollisionOptions {
        excluded: vec!["mug".into()],
        ..CollisionOptions::default()
    };
    let err = CollisionWorld::from_scene(&scene, &panda, &bad).unwrap_err();
    assert_eq!(err.to_string(), "no obstacle named `mug`");

    // A hull from perception: the corners of a 0.1 m cube at the hand.
    let q = tcp_at(&panda, 0.4, 0.15, 0.4);
    assert!(world.is_free(&q));
    let corners: Vec<Point3<f64>> = (0..8)
        .map(|i| {
            let s = |b: i32| if i & b != 0 { 0.05 } else { -0.05 };
            Point3::new(s(1), s(2), s(4))
        })
        .collect();
    let hull = CollisionShape::convex_hull(&corners).unwrap();
    world
        .add_obstacle("scan", hull, Isometry3::translation(0.4, 0.15, 0.4))
        .unwrap();
    assert!(!world.is_free(&q));
    assert!(
        world
            .contacts(&q)
            .iter()
            .all(|c| c.second == Body::Obstacle("scan".into()))
    );
    world
        .set_obstacle_pose("scan", Isometry3::translation(-0.4, 0.6, 0.4))
        .unwrap();
    assert!(world.is_free(&q));
    assert!(matches!(
        world.add_obstacle(
            "plate",
            CollisionShape::cylinder(0.1, 0.1).unwrap(),
            Isometry3::identity()
        ),
        Err(WorldError::DuplicateObstacle(_))
    ));
    // Ignoring the hand's bodies against an obstacle lets them touch it.
    world
        .set_obstacle_pose("scan", Isometry3::translation(0.4, 0.15, 0.4))
        .unwrap();
    for link in world
        .contacts(&q)
        .iter()
        .filter_map(|c| match c.first {
            Body::Robot(l) => Some(l),
            _ => None,
        })
        .collect::<Vec<_>>()
    {
        world.ignore_link(link, "scan").unwrap();
    }
    assert!(world.is_free(&q));
}
