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
