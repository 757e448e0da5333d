//! A skill bundle: a folder holding `skill.toml`, the policy and discriminator models and the
//! sub-goal dataset, opened into the run-time skill φ = ⟨v̄, ω, π, Θ, σ⟩.

use std::path::Path;

use crate::{
    Discriminator, OnnxRuntime, Policy, SkillError, SkillManifest, SubGoalDataset, SubGoalGenerator,
};

/// A loaded skill: its manifest (arguments, operator, spaces), π, Θ and σ.
#[derive(Debug)]
pub struct SkillBundle {
    /// The validated manifest.
    pub manifest: SkillManifest,
    /// π.
    pub policy: Policy,
    /// Θ.
    pub discriminator: Discriminator,
    /// σ.
    pub sub_goals: SubGoalGenerator,
}

impl SkillBundle {
    /// Opens the bundle folder `dir`: validates the manifest, loads both models through the
    /// process's ONNX Runtime and checks their signatures, reads the dataset and checks its
    /// dimensions against the state and goal spaces, and builds the KD-tree.
    pub fn open(dir: &Path) -> Result<Self, SkillError> {
        let manifest = SkillManifest::load(dir)?;
        let runtime = OnnxRuntime::get()?;
        let policy = Policy::load(runtime, &manifest.policy, &manifest.spaces)?;
        let discriminator =
            Discriminator::load(runtime, &manifest.discriminator, &manifest.spaces)?;
        let sub_goals = open_sub_goals(&manifest)?;
        Ok(Self {
            manifest,
            policy,
            discriminator,
            sub_goals,
        })
    }
}

/// Reads the manifest's dataset and builds σ, checking the dataset against the spaces. Needs
/// no ONNX Runtime: the planner can ground sub-goals without loading the models.
pub fn open_sub_goals(manifest: &SkillManifest) -> Result<SubGoalGenerator, SkillError> {
    let data = SubGoalDataset::read(&manifest.dataset)?;
    let shape = data.shape();
    let spaces = &manifest.spaces;
    for (what, got, want) in [
        ("state_dim", shape.state_dim, spaces.state.len()),
        ("goal_dim", shape.goal_dim, spaces.goal.len()),
    ] {
        if got != want {
            return Err(SkillError::dataset(
                &manifest.dataset.join("format.toml"),
                format!("field `{what}`"),
                format!(
                    "{got}, but {} declares {want} (spaces.{})",
                    manifest.file.display(),
                    if what == "state_dim" { "state" } else { "goal" }
                ),
            ));
        }
    }
    SubGoalGenerator::new(data, &spaces.state)
}
