//! Probabilistic skills at run time: the part of an ORL-TAMP skill φ = ⟨v̄, ω, π, Θ, σ⟩ that
//! the planner and the executive load, never the training code (which lives with the
//! environments and is not linked into the planner process).
//!
//! - [`SkillManifest`]: a bundle's `skill.toml` (name, arguments, PDDL operator, spaces,
//!   epsilon, k, versions, file names), validated with `file:line:column` errors;
//! - [`Policy`] (π) and [`Discriminator`] (Θ): ONNX models run by ONNX Runtime through `ort`,
//!   with their tensor names and shapes checked against the manifest;
//! - [`SubGoalDataset`] and [`DatasetWriter`]: the {x0, x_g, x̂_g, s} records as `.npy`
//!   columns readable from NumPy;
//! - [`SubGoalGenerator`] (σ): a kiddo KD-tree over the initial states, candidate
//!   substitutions and the most optimistic one under a caller's predicate;
//! - [`SkillBundle`]: all of the above opened from one folder.
//!
//! ONNX Runtime is loaded at run time from the PyPI wheel that `scripts/onnxruntime` installs
//! (see [`runtime`]). This crate must never depend on the simulator, the planner or IPC.
//! `docs/skills.md` documents the bundle, the model signatures and the dataset format.

pub mod bundle;
pub mod dataset;
pub mod discriminator;
mod error;
mod inference;
pub mod manifest;
mod onnx_file;
pub mod policy;
pub mod retrieve;
pub mod runtime;
mod signature;
pub mod space;
pub mod sub_goal;

pub use bundle::{SkillBundle, open_sub_goals};
pub use dataset::{DatasetShape, DatasetWriter, EpisodeOutcome, SubGoalDataset};
pub use discriminator::Discriminator;
pub use error::SkillError;
pub use manifest::{
    ActionScaling, DiscriminatorInput, DiscriminatorSpec, EdgePushMotion, MotionSpec, ObjectState,
    ObservationKind, PlanningSpec, PolicySpec, ProbabilityKind, SkillManifest, Spaces, SweepMotion,
    Versions,
};
pub use policy::Policy;
pub use runtime::{OnnxRuntime, locate_library};
pub use space::Space;
pub use sub_goal::{
    NearInitialState, Neighbourhood, OptimisticSubstitution, SubGoalGenerator, Substitution,
};

#[cfg(test)]
mod tests {
    /// The planner and the executive hold skills on their own threads.
    #[test]
    fn skills_can_move_between_threads() {
        fn send<T: Send>() {}
        fn sync<T: Sync>() {}
        send::<crate::SkillBundle>();
        send::<crate::Policy>();
        send::<crate::Discriminator>();
        sync::<crate::SubGoalGenerator>();
        sync::<crate::OnnxRuntime>();
    }
}
