//! The trained bundles committed under `models/` open and answer: the stack runs without
//! training first.

use crate::common;

use std::path::PathBuf;

use orl_skills::{DiscriminatorInput, SkillBundle};

fn bundle(name: &str) -> Option<SkillBundle> {
    common::runtime()?;
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(name);
    Some(SkillBundle::open(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())))
}

#[test]
fn the_retrieve_bundle_opens_and_proposes_sub_goals() {
    let Some(mut b) = bundle("retrieve") else {
        return;
    };
    assert_eq!(b.manifest.name, "retrieve");
    let data = b.sub_goals.dataset();
    assert!(data.pairs() >= 1000, "{} pairs", data.pairs());
    let x0 = data.initial_state(0).to_vec();
    // Θ answers a probability; σ proposes a substitution near a stored initial state.
    let x: Vec<f32> = x0.iter().map(|&v| v as f32).collect();
    let p = b.discriminator.success_probability(&x).unwrap();
    assert!((0.0..=1.0).contains(&p));
    let best = b
        .sub_goals
        .most_optimistic(&x0, b.manifest.k, |_| true)
        .unwrap();
    assert!(best.is_some(), "no successful pair near a stored x0");
    // The policy takes the 12-element observation (state, goal, pull-frame elements).
    assert_eq!(b.manifest.spaces.observation.len(), 12);
    let action = b.policy.act(&[0.5; 12], None).unwrap();
    assert_eq!(action.len(), 3);
}

#[test]
fn the_edge_push_bundle_opens_and_reads_images() {
    let Some(mut b) = bundle("edge-push") else {
        return;
    };
    assert_eq!(b.manifest.name, "edgepush");
    assert_eq!(
        b.manifest.discriminator.input_space,
        DiscriminatorInput::Observation
    );
    // A table with the plate in the middle of the image.
    let mut image = vec![1.0f32; 48 * 64];
    for v in 18..30 {
        for u in 26..38 {
            image[v * 64 + u] = 2.0;
        }
    }
    let p = b.discriminator.success_probability(&image).unwrap();
    assert!((0.0..=1.0).contains(&p));
    let action = b.policy.act(&image, None).unwrap();
    assert_eq!(action.len(), 3);
    assert!(b.sub_goals.dataset().pairs() >= 500);
}

/// The sweep bundle: its `[motion]` is the sweep the arm carries out, and its policy reads
/// Retrieve's observation as the planner builds it (`orl_skills::retrieve::pull_observation`).
#[test]
fn the_retrieve_sweep_bundle_opens_and_acts_on_the_pull_observation() {
    use orl_skills::retrieve::{PullFrame, SweepSpace, TableTop, pull_observation};
    use orl_skills::{MotionSpec, ObservationKind};
    let Some(mut b) = bundle("retrieve-sweep") else {
        return;
    };
    let Some(MotionSpec::Sweep(motion)) = b.manifest.motion else {
        panic!("no sweep [motion]: {:?}", b.manifest.motion)
    };
    assert_eq!(motion.space(), SweepSpace::default());
    let planning = b.manifest.planning.clone().expect("a [planning] table");
    assert_eq!(
        planning.policy_observation,
        Some(ObservationKind::PullFrame)
    );
    let table = TableTop {
        centre: nalgebra::Vector2::new(0.75, 0.0),
        half: nalgebra::Vector2::new(0.5, 0.25),
    };
    // The bar near the base, a cup beyond reach, the goal within it.
    let state = [0.45, -0.1, 0.0, 0.9, 0.05, 0.3];
    let goal = [0.5, 0.0];
    let space = &b.manifest.spaces.observation;
    let observation = pull_observation(&state, goal, &table, |o| {
        for (v, (lo, hi)) in o.iter_mut().zip(space.low().iter().zip(space.high())) {
            *v = v.clamp(*lo as f32, *hi as f32);
        }
    });
    assert_eq!(observation.len(), space.len());
    let action = b.policy.act(&observation, None).unwrap();
    assert_eq!(action.len(), 3);
    assert!(
        action.iter().all(|a| (-1.0..=1.0).contains(a)),
        "{action:?}"
    );
    // The sweep it asks for sets the grip down between the cup and the goal.
    let frame = PullFrame::new(
        nalgebra::Vector2::new(0.9, 0.05),
        nalgebra::Vector2::from(goal.map(f64::from)),
        &table,
    );
    let sweep = motion.space().sweep(&action, &frame, 0.028, 0.02);
    let axis = nalgebra::Vector2::new(sweep.set_down_yaw.cos(), sweep.set_down_yaw.sin());
    let grip = nalgebra::Vector2::from(sweep.set_down) + axis * sweep.grip;
    assert!((0.6..0.9).contains(&grip.x), "grip at {grip}");
    let x: Vec<f32> = state.to_vec();
    let p = b.discriminator.success_probability(&x).unwrap();
    assert!((0.0..=1.0).contains(&p));
}
