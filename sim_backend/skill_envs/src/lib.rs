//! Retrieve and EdgePush environments on the simulation backend, stepped in parallel.
//!
//! The RL skills of ORL-TAMP are trained and evaluated here: [`RetrieveEnv`] (slide an
//! out-of-reach object back with the bar) and [`EdgePushEnv`] (push a plate over the
//! table's edge until it can be grasped from the side), behind one small [`Env`] trait over
//! flat `f32` vectors with Gymnasium's reset/step contract, and [`VecEnv`] to step many of
//! them on rayon. Each episode is drawn from one seed (the scenario's domain randomisation,
//! the sub-goal, the sensor noise), and the same seed gives the same trajectory to the bit
//! on any number of threads.
//!
//! Three execution modes ([`ExecutionMode`]), the same objects and tables (rapier bodies with
//! the scene's masses and frictions) in all:
//! - `Kinematic` (training): the effector is one kinematic body moved along the action's
//!   straight line at constant speed: the held bar, or the closed fingers' box.
//! - `KinematicInReach`: the same, but a motion the hand could not follow within the
//!   Panda's reach (IK along the line, with the grasp the arm would take) is refused before
//!   anything moves, as the arm mode refuses it.
//! - `Arm` (evaluation): the Panda of `orl_sim_world::SimWorld` does it, tracking the line by
//!   differential IK at 1 kHz under the joint-limit reflexes, grasping the bar with the
//!   simulated hand and going home between actions.
//!
//! Objects only ever end where the physics put them. Every step reports the effect state
//! (the object's pose after the skill) for the dataset of the state discriminator and the
//! sub-goal generator.
//!
//! This crate must never depend on the planner's search, the executive or IPC.

#![warn(missing_docs)]

mod arm_cell;
mod cell;
pub mod edge_grasp;
pub mod edge_push;
mod edge_push_expert;
pub mod env;
pub mod line_profile;
mod reach;
pub mod retrieve;
mod retrieve_expert;
pub mod space;
mod tabletop_cell;
pub mod vec_env;

pub use cell::EffectorSpeed;
pub use edge_grasp::{BoxObstacle, EdgeGraspCheck};
pub use edge_push::{EdgePushConfig, EdgePushEnv, EdgePushGoal, LabelSource};
pub use env::{
    EffectState, Env, EnvError, ExecutionMode, GoalLayout, Step, StepInfo, TOPPLED_TILT_DEG,
};
pub use orl_depth_camera::top_down::TopDownDepth;
pub use retrieve::{
    PullFrame, RetrieveAction, RetrieveConfig, RetrieveEnv, Sweep, SweepConfig, TableTop,
};
pub use space::BoxSpace;
pub use tabletop_cell::PUSHER_HALF_EXTENTS;
pub use vec_env::{VecEnv, VecStep, episode_seed};
