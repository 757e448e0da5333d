//! `orl train` as a user runs it: the `orl-train` binary on the shipped smoke recipes, from
//! the workspace root, end to end (SAC, export, evaluations, data, Θ, optimism, PPO, report)
//! to a bundle that `orl_skills::SkillBundle::open` loads and that answers a policy step and
//! a Θ query. A few hundred steps each: the pipeline, not the skill, is what is checked.

use crate::common;

use std::process::Command;

use orl_skills::SkillBundle;

/// Runs `orl-train <skill> --recipe <recipe>` into a scratch folder; returns the bundle.
fn train(skill: &str, recipe: &str) -> SkillBundle {
    let dir = common::scratch(&format!("cli-{skill}"));
    let out = dir.join(skill);
    let output = Command::new(env!("CARGO_BIN_EXE_orl-train"))
        .current_dir(orl_test_support::workspace_root())
        .args([skill, "--recipe", recipe, "--workers", "2"])
        .arg("--out")
        .arg(&out)
        .arg("--run-dir")
        .arg(dir.join("run"))
        .env("RUST_LOG", "warn")
        .output()
        .expect("running orl-train");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "orl-train {skill} failed ({}):\n{stdout}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    // The report it prints is the one it wrote.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(stdout.contains(report.lines().next().unwrap()), "{stdout}");
    SkillBundle::open(&out).unwrap_or_else(|e| panic!("{}: {e}", out.display()))
}

#[test]
fn orl_train_retrieve_writes_a_bundle_that_loads() {
    if common::runtime().is_none() {
        return;
    }
    let mut bundle = train("retrieve", "training/learning/recipes/smoke-retrieve.toml");
    assert_eq!(bundle.manifest.name, "retrieve");
    assert_eq!(bundle.sub_goals.dataset().pairs(), 10);
    let x0: Vec<f32> = bundle
        .sub_goals
        .dataset()
        .initial_state(0)
        .iter()
        .map(|&v| v as f32)
        .collect();
    let p = bundle.discriminator.success_probability(&x0).unwrap();
    assert!((0.0..=1.0).contains(&p), "Θ {p}");
    let observation = vec![0.5; bundle.manifest.spaces.observation.len()];
    let action = bundle.policy.act(&observation, None).unwrap();
    assert_eq!(action.len(), 3);
}

#[test]
fn orl_train_edge_push_writes_a_bundle_that_loads() {
    if common::runtime().is_none() {
        return;
    }
    let mut bundle = train(
        "edge-push",
        "training/learning/recipes/smoke-edge-push.toml",
    );
    assert_eq!(bundle.manifest.name, "edgepush");
    assert_eq!(bundle.sub_goals.dataset().pairs(), 6);
    let image = vec![1.0f32; bundle.manifest.spaces.observation.len()];
    let p = bundle.discriminator.success_probability(&image).unwrap();
    assert!((0.0..=1.0).contains(&p), "Θ {p}");
    let action = bundle.policy.act(&image, None).unwrap();
    assert_eq!(action.len(), 3);
}

#[test]
fn the_smoke_recipes_parse() {
    let root = orl_test_support::workspace_root();
    let dir = root.join("training/learning/recipes");
    orl_training::RetrieveRecipe::load(&dir.join("smoke-retrieve.toml")).unwrap();
    orl_training::EdgePushRecipe::load(&dir.join("smoke-edge-push.toml")).unwrap();
}
