//! EdgePush: the graspable criterion on constructed overhangs, pushes that reach it or
//! drop the plate, and the labelled depth observation.

use crate::support;

use nalgebra::{Isometry3, Point3};
use orl_depth_camera::top_down::{LABEL_BEYOND_EDGE, LABEL_OBJECT, LABEL_TABLE};
use orl_skill_envs::{
    BoxObstacle, EdgeGraspCheck, EdgePushConfig, EdgePushEnv, Env, EnvError, ExecutionMode,
    LabelSource, TopDownDepth,
};
use support::*;

fn env(labels: LabelSource) -> EdgePushEnv {
    EdgePushEnv::new(
        scenario("edge-push"),
        EdgePushConfig {
            labels,
            ..EdgePushConfig::default()
        },
    )
    .unwrap()
}

fn plate_scene(y: f64) -> orl_scenario::SceneInstance {
    let mut scene = scenario("edge-push").nominal();
    place(&mut scene, "plate", 0.6, y, 0.0);
    scene
}

fn pose_of(scene: &orl_scenario::SceneInstance) -> Isometry3<f64> {
    scene.object("plate").unwrap().pose
}

#[test]
fn a_plate_half_over_the_edge_is_graspable_and_one_in_the_middle_is_not() {
    let env = env(LabelSource::GroundTruth);
    // The low table's +y side is at y = 0.25; the plate has radius 0.08.
    let half_over = plate_scene(0.25);
    assert!(
        env.graspable(&half_over, &pose_of(&half_over), None)
            .unwrap()
    );
    let middle = plate_scene(0.0);
    assert!(!env.graspable(&middle, &pose_of(&middle), None).unwrap());
    let flush = plate_scene(0.17);
    assert!(!env.graspable(&flush, &pose_of(&flush), None).unwrap());
    // Only grasps from beyond the edge are free, and a pusher standing there blocks some.
    let check = EdgeGraspCheck::new(&half_over.objects[0].shape, &orl_robot_model::Panda::new());
    assert_eq!(check.len(), 16);
    let tables: Vec<BoxObstacle> = half_over.tables.iter().map(BoxObstacle::table).collect();
    let free = check.free_grasps(&pose_of(&half_over), &tables);
    assert!(!free.is_empty());
    for &k in &free {
        let approach = check.grasps()[k].object_to_tcp.translation.vector;
        assert!(
            approach.y > 0.0,
            "grasp {k} from {approach} is over the table"
        );
    }
    let mut with_pusher = tables.clone();
    with_pusher.push(BoxObstacle {
        pose: Isometry3::translation(0.6, 0.25 + 0.1, 0.15 + 0.03),
        half_extents: nalgebra::Vector3::from(orl_skill_envs::PUSHER_HALF_EXTENTS),
    });
    let left = check.free_grasps(&pose_of(&half_over), &with_pusher);
    assert!(left.len() < free.len(), "{left:?} vs {free:?}");
    let pusher = Point3::new(0.6, 0.35, 0.18);
    assert_eq!(
        env.graspable(&half_over, &pose_of(&half_over), Some(pusher))
            .unwrap(),
        !left.is_empty()
    );
    // Box plates too.
    let mut boxed = scenario("edge-push").nominal();
    boxed.objects[0].shape = orl_scenario::Shape::Cuboid {
        half_extents: nalgebra::Vector3::new(0.08, 0.08, 0.015),
    };
    place(&mut boxed, "plate", 0.6, 0.25, 0.0);
    assert!(env.graspable(&boxed, &pose_of(&boxed), None).unwrap());
    place(&mut boxed, "plate", 0.6, 0.0, 0.0);
    assert!(!env.graspable(&boxed, &pose_of(&boxed), None).unwrap());
}

#[test]
fn pushing_the_plate_off_the_table_is_penalised() {
    let mut env = env(LabelSource::GroundTruth);
    env.reset_to(plate_scene(0.17), None, 1).unwrap();
    // From the -y side (angle 3 pi / 2), straight at the centre, the full 0.2 m.
    let step = env.step(&[0.75, 0.5, 1.0]).unwrap();
    assert!(
        step.info.off_table,
        "plate at {}",
        step.info.effect.object.translation.vector
    );
    assert_eq!(step.reward, -5.0);
    assert!(step.terminated && !step.info.success);
}

#[test]
fn pushing_the_plate_over_the_edge_far_enough_makes_it_graspable() {
    push_to_graspable(ExecutionMode::Kinematic);
}

#[test]
fn the_arm_pushes_the_plate_with_its_closed_fingers_too() {
    push_to_graspable(ExecutionMode::Arm);
}

fn push_to_graspable(mode: ExecutionMode) {
    let mut env = EdgePushEnv::new(
        scenario("edge-push"),
        EdgePushConfig {
            mode,
            ..EdgePushConfig::default()
        },
    )
    .unwrap();
    let first = env.reset_to(plate_scene(0.1), None, 1).unwrap();
    // A short push first: still on the table, not graspable, -5.
    let step = env.step(&[0.75, 0.5, 0.5]).unwrap();
    let y = step.info.effect.object.translation.y;
    assert!(
        step.info.execution_failure.is_none(),
        "{:?}",
        step.info.execution_failure
    );
    assert!(
        !step.info.success && !step.terminated && !step.truncated,
        "plate at y = {y}"
    );
    assert_eq!(step.reward, -5.0);
    assert!(y > 0.1 + 0.02, "the plate moved: y = {y}");
    assert_ne!(first, step.observation, "the image shows the move");
    // Then until about 6 cm overhang.
    let push = ((0.24 - y) + 0.15 - 0.08 - 0.01) / 0.2;
    let step = env.step(&[0.75, 0.5, push as f32]).unwrap();
    let p = step.info.effect.object.translation.vector;
    assert!(
        step.info.execution_failure.is_none(),
        "{:?}",
        step.info.execution_failure
    );
    assert!(step.info.success, "plate at {p}");
    assert!(!step.info.off_table);
    assert_eq!(step.reward, 10.0);
    assert!(step.terminated);
}

#[test]
fn initial_states_are_never_graspable_and_observations_are_label_images() {
    let mut env = env(LabelSource::GroundTruth);
    assert_eq!(
        env.observation_space().shape,
        vec![TopDownDepth::HEIGHT, TopDownDepth::WIDTH]
    );
    assert_eq!(env.observation_space().len(), 64 * 48);
    assert_eq!(env.action_space().shape, vec![3]);
    for seed in 0..10 {
        let obs = env.reset(seed).unwrap();
        assert!(env.observation_space().contains(&obs));
        assert!(obs.iter().all(|&l| l == 0.0 || l == 1.0 || l == 2.0));
        // The camera is centred on the object.
        assert_eq!(obs[24 * 64 + 32], 2.0, "seed {seed}");
        let scene = env.scene().unwrap().clone();
        let pose = env.effect_state().unwrap().object;
        assert!(!env.graspable(&scene, &pose, None).unwrap());
    }
    // A start that is graspable already is refused.
    let err = env.reset_to(plate_scene(0.25), None, 0).unwrap_err();
    assert!(
        matches!(&err, EnvError::GraspableAtStart { object, .. } if object == "plate"),
        "{err}"
    );
}

#[test]
fn depth_labels_match_the_bodies_seen() {
    let mut env = env(LabelSource::Depth);
    // Near the +y edge: the top of the image (rows of +y) sees past the edge.
    env.reset_to(plate_scene(0.16), None, 3).unwrap();
    let (labels, frame) = env.label_frame().unwrap();
    let (w, h) = (frame.width as usize, frame.height as usize);
    assert_eq!((w, h), (128, 96));
    let scene = env.scene().unwrap();
    let truth = |l: u16| match frame_name(&env, l).as_deref() {
        Some("plate") => LABEL_OBJECT,
        Some("low_table") => LABEL_TABLE,
        _ => LABEL_BEYOND_EDGE,
    };
    let agree = labels
        .iter()
        .zip(&frame.labels)
        .filter(|(a, b)| **a == truth(**b))
        .count();
    assert!(
        agree as f64 >= 0.97 * (w * h) as f64,
        "{agree} of {}",
        w * h
    );
    assert_eq!(labels[(h / 2) * w + w / 2], LABEL_OBJECT);
    assert_eq!(labels[w / 2], LABEL_BEYOND_EDGE, "top row is past the edge");
    assert_eq!(
        labels[(h - 1) * w + w / 2],
        LABEL_TABLE,
        "bottom row is table"
    );
    let _ = scene;
    // The downsampled observation keeps the layout.
    let obs = TopDownDepth::downsample(&labels, w, h);
    assert_eq!(obs.len(), 64 * 48);
    assert_eq!(obs[32], 0.0);
    assert_eq!(obs[47 * 64 + 32], 1.0);
}

fn frame_name(env: &EdgePushEnv, label: u16) -> Option<String> {
    // Label k + 1 is body k: the floor, then the tables and the objects in scene order.
    let scene = env.scene()?;
    let names: Vec<String> = std::iter::once(orl_sim_world::FLOOR.to_string())
        .chain(scene.tables.iter().map(|t| t.name.clone()))
        .chain(scene.objects.iter().map(|o| o.name.clone()))
        .collect();
    (label as usize)
        .checked_sub(1)
        .and_then(|i| names.get(i).cloned())
}

/// The scripted demonstrator makes the plate graspable on seeded episodes (cylinders and
/// boxes) without dropping it, in few pushes, with actions inside the action space.
#[test]
fn the_demonstrator_makes_the_object_graspable() {
    let mut env = env(LabelSource::GroundTruth);
    assert!(env.demonstration().is_none(), "no episode running yet");
    let mut shapes = std::collections::BTreeSet::new();
    for seed in 0..8 {
        env.reset(500 + seed).unwrap();
        let shape = env.scene().unwrap().object("plate").unwrap().shape;
        shapes.insert(matches!(shape, orl_scenario::Shape::Cylinder { .. }));
        let mut steps = 0;
        let last = loop {
            let action = env.demonstration().unwrap();
            assert!(action.iter().all(|a| (0.0..=1.0).contains(a)), "{action:?}");
            let step = env.step(&action).unwrap();
            steps += 1;
            if step.terminated || step.truncated {
                break step;
            }
        };
        assert!(
            last.info.success && !last.info.off_table,
            "seed {seed}: {shape:?} not graspable after {steps} pushes"
        );
        assert!(steps <= 4, "seed {seed}: {steps} pushes");
        assert!(env.demonstration().is_none(), "the episode is over");
    }
    assert_eq!(shapes.len(), 2, "both shapes drawn");
}

/// With the simulated arm: the transit to each push goes around the high table beside the
/// low one (an IK solution clear of it, RRT-Connect where the straight joint segment would
/// hit it), so the demonstrator's pushes are carried out on most seeds (0.80 over 50 in
/// `examples/env_studies/edge_push_expert.rs`; 0.23 with straight transits to the nearest IK solution).
#[test]
fn the_arm_carries_out_the_demonstrators_pushes_around_the_high_table() {
    let mut env = EdgePushEnv::new(
        scenario("edge-push"),
        EdgePushConfig {
            mode: ExecutionMode::Arm,
            ..EdgePushConfig::default()
        },
    )
    .unwrap();
    let successes = demonstrator_successes(&mut env, 1_000_000..1_000_010);
    assert!(successes >= 7, "{successes} of 10");
}

/// The clutter scenario's scene with the plate at `plate` and the cup at `cup` (the bar
/// far off, at the table's far end).
fn clutter_scene(plate: [f64; 2], cup: [f64; 2]) -> orl_scenario::SceneInstance {
    let mut scene = scenario("edge-push-clutter").nominal();
    place(&mut scene, "plate", plate[0], plate[1], 0.0);
    place(&mut scene, "cup", cup[0], cup[1], 0.0);
    place(&mut scene, "bar", 1.05, -0.15, 0.0);
    scene
}

fn clutter_env() -> EdgePushEnv {
    EdgePushEnv::new(scenario("edge-push-clutter"), EdgePushConfig::default()).unwrap()
}

/// Other objects on the table are what the policy must see and respect: they read as
/// object in the ground-truth labels (as the depth labelling reads them), they obstruct
/// edge grasps, and one pushed off the table is a fall.
#[test]
fn other_objects_are_seen_obstruct_grasps_and_their_falls_count() {
    let mut env = clutter_env();
    // Seen: every pixel of the cup is labelled object, and the cup is in view.
    env.reset_to(clutter_scene([0.6, 0.0], [0.72, 0.0]), None, 2)
        .unwrap();
    let (labels, frame) = env.label_frame().unwrap();
    let cup: Vec<usize> = (0..labels.len())
        .filter(|&i| frame_name(&env, frame.labels[i]).as_deref() == Some("cup"))
        .collect();
    assert!(cup.len() > 20, "{} cup pixels", cup.len());
    assert!(cup.iter().all(|&i| labels[i] == LABEL_OBJECT));

    // Obstructing: half over the +y edge the plate is graspable, but not with the bar
    // held along the edge where the hand comes (on this table's layout nothing standing on it reaches
    // there; the check is a query over whatever scene it is given).
    let free = clutter_scene([0.6, 0.25], [1.1, 0.0]);
    assert!(env.graspable(&free, &pose_of(&free), None).unwrap());
    let blocked = (0..8).map(|k| 0.34 + 0.02 * f64::from(k)).find(|&y| {
        let mut held = free.clone();
        let bar = held.objects.iter_mut().find(|o| o.name == "bar").unwrap();
        bar.pose.translation.vector = nalgebra::Vector3::new(0.6, y, 0.17);
        !env.graspable(&held, &pose_of(&held), None).unwrap()
    });
    assert!(
        blocked.is_some(),
        "the bar along the edge obstructs no grasp"
    );

    // A fall: pushing the plate towards the +y edge drives the cup there off the table.
    env.reset_to(clutter_scene([0.6, 0.1], [0.6, 0.225]), None, 1)
        .unwrap();
    let step = env.step(&[0.75, 0.5, 1.0]).unwrap();
    let cup = env.scene().unwrap().object("cup").unwrap().pose;
    assert!(
        step.info.off_table,
        "the cup started at {}",
        cup.translation.vector
    );
    assert_eq!(step.reward, -5.0);
    assert!(step.terminated && !step.info.success);
}

/// A start where the plate overlaps another object is refused as one to redraw, and
/// `reset` never returns one.
#[test]
fn overlapping_starts_are_redrawn() {
    let mut env = clutter_env();
    let err = env
        .reset_to(clutter_scene([0.6, 0.0], [0.65, 0.02]), None, 0)
        .unwrap_err();
    assert!(
        matches!(&err, EnvError::OverlapAtStart { object, other, .. }
            if object == "plate" && other == "cup"),
        "{err}"
    );
    assert!(err.redraws());
    for seed in 0..20 {
        env.reset(seed).unwrap();
        let scene = env.scene().unwrap();
        let plate = scene.object("plate").unwrap();
        assert!(
            scene
                .objects
                .iter()
                .all(|o| o.name == "plate" || !plate.footprint_overlaps(o)),
            "seed {seed}"
        );
    }
}
