//! Training of the skills of ORL-TAMP on burn: SAC and PPO over `skill_envs` environments,
//! the state discriminators, learning curves, and the ONNX export that the `skills` crate
//! loads at run time.
//!
//! This crate is never linked by the real-time processes: they only see the ONNX files it
//! writes. All learners run on burn's CPU backend (`flex`) with autodiff; every random draw
//! (initialisation, exploration noise, minibatches, environment seeds) comes from the run's
//! seed, and checkpoints hold everything needed to continue a run exactly.
//!
//! - [`train_sac`] / [`train_ppo`]: train in a [`RunDir`], with checkpoints and resumption,
//!   writing `curve.csv` and `curve.png`; [`plot_return_curves`] draws SAC beside PPO.
//! - [`export_policy_onnx`], [`export_discriminator_onnx`]: the deterministic policy
//!   `tanh(mean)` and the discriminator's probability, with the tensor names and dynamic
//!   batch axis of `docs/skills.md`.
//! - [`MlpDiscriminator`], [`CnnDiscriminator`], [`train_discriminator`]: Θ, trained with
//!   binary cross-entropy on a held-out split.

#![warn(missing_docs)]

pub mod bundle_writer;
pub mod datagen;
pub mod discriminator;
pub mod edge_push_data;
mod error;
pub mod evaluate;
pub mod export;
pub mod heatmap;
mod her;
pub mod nets;
pub mod optimism;
pub mod plot;
pub mod ppo;
pub mod recipe;
pub mod recipe_edge_push;
mod recipe_stages;
pub mod replay;
pub mod run;
pub mod sac;
pub mod select;
pub mod theta;

use std::path::Path;
use std::sync::Mutex;

use burn::module::Module;
use burn::tensor::Device;
use orl_skill_envs::{BoxSpace, VecStep};

pub use discriminator::{
    CnnDiscriminator, DiscriminatorConfig, DiscriminatorNet, DiscriminatorReport, LabelledSet,
    MlpDiscriminator, train_discriminator,
};
pub use error::TrainError;
pub use export::{ExportNames, export_discriminator_onnx, export_policy_onnx};
pub use plot::{plot_curve_files, plot_loss_curves, plot_return_curves, plot_runs};
pub use ppo::{Ppo, PpoConfig, PpoOutcome, train_ppo};
pub use replay::ReplayBuffer;
pub use run::{EpisodeRecord, RunDir, read_config, read_curve};
pub use sac::{Sac, SacConfig, SacLosses, SacOutcome, train_sac};

pub use bundle_writer::{BundleSpec, write_bundle};
pub use datagen::{DataConfig, generate_dataset};
pub use discriminator::train_discriminator_grouped;
pub use evaluate::{
    Actor, EvaluationReport, FailureCause, FailureCauses, OnnxActor, SacActor, evaluate,
    wilson_interval,
};
pub use export::export_image_policy_onnx;
pub use optimism::{OptimismConfig, OptimismReport, TopGraspReachable, measure_optimism};
pub use recipe::{RecipeOptions, RecipeReport, RetrieveRecipe, Stage, run_retrieve};
pub use recipe_edge_push::{EdgePushRecipe, EdgePushReport, run_edge_push};
pub use recipe_stages::PpoSummary;
pub use theta::{BinaryScores, ThetaReport, train_theta};

/// burn's parameter initialisation draws from one process-wide generator; networks are
/// built under this lock right after seeding it, so concurrent runs stay reproducible.
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// The CPU autodiff device, its initialisation generator seeded with `seed`; the guard
/// must be held while the networks are built.
pub(crate) fn training_device(seed: u64) -> (Device, std::sync::MutexGuard<'static, ()>) {
    let guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let device = Device::flex().autodiff();
    device.seed(seed);
    (device, guard)
}

/// Forces burn's lazy parameter initialisation (done at the first read otherwise, which
/// could happen outside the seeded lock or separately in clones).
pub(crate) trait Initialized: Module + Sized {
    fn initialized(self) -> Self {
        struct Touch;
        impl burn::module::ModuleVisitor for Touch {
            fn visit_float<const D: usize>(
                &mut self,
                param: &burn::module::Param<burn::tensor::Tensor<D>>,
            ) {
                let _ = param.val();
            }
        }
        self.visit(&mut Touch);
        self
    }
}

impl<M: Module> Initialized for M {}

/// Saves `module`'s parameters as a burn record (burnpack) at `path`.
pub(crate) fn save_module<M: Module>(module: &M, path: &Path) -> Result<(), TrainError> {
    module
        .clone()
        .save_file(path)
        .map_err(|e| TrainError::record(path, e))
}

/// Loads the record at `path` into `module` (same structure).
pub(crate) fn load_module<M: Module>(module: M, path: &Path) -> Result<M, TrainError> {
    if !path.is_file() {
        return Err(TrainError::format(path, "checkpoint file missing"));
    }
    module
        .try_load_file(path)
        .map_err(|e| TrainError::record(path, e))
}

/// Refuses action spaces the learners cannot map [-1, 1] onto.
pub(crate) fn check_action_space(space: &BoxSpace) -> Result<(), TrainError> {
    for (i, (lo, hi)) in space.low.iter().zip(&space.high).enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(TrainError::config(
                "action_space",
                format!("element {i}: [{lo}, {hi}]"),
                "the learners need finite bounds with low < high",
            ));
        }
    }
    Ok(())
}

/// Maps actions in [-1, 1] (row-major, any number of rows) affinely onto `space`'s bounds,
/// clamped into them: the `"normalized"` action scaling of the skill manifest.
pub fn to_env_actions(normalized: &[f32], space: &BoxSpace) -> Vec<f32> {
    let n = space.len();
    normalized
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let (lo, hi) = (space.low[i % n], space.high[i % n]);
            (lo + (v.clamp(-1.0, 1.0) + 1.0) * 0.5 * (hi - lo)).clamp(lo, hi)
        })
        .collect()
}

/// The inverse of [`to_env_actions`]: actions in `space`'s units onto [-1, 1].
pub fn from_env_actions(actions: &[f32], space: &BoxSpace) -> Vec<f32> {
    let n = space.len();
    actions
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let (lo, hi) = (space.low[i % n], space.high[i % n]);
            (2.0 * (v - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
        })
        .collect()
}

/// Sums rewards per environment and emits a curve row at each episode end.
pub(crate) struct EpisodeTracker {
    returns: Vec<f32>,
}

impl EpisodeTracker {
    pub(crate) fn new(envs: usize) -> Self {
        Self {
            returns: vec![0.0; envs],
        }
    }

    /// Adds `step`'s rewards; returns the episodes it ended, stamped with `steps`.
    pub(crate) fn record(&mut self, step: &VecStep, steps: u64) -> Vec<EpisodeRecord> {
        let mut ended = Vec::new();
        for (i, ret) in self.returns.iter_mut().enumerate() {
            *ret += step.rewards[i];
            if step.terminated[i] || step.truncated[i] {
                ended.push(EpisodeRecord {
                    steps,
                    episode_return: *ret,
                    success: step.infos[i].success,
                });
                *ret = 0.0;
            }
        }
        ended
    }
}
