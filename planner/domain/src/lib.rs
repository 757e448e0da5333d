//! The manipulation domain of the Panda cell, as the planner sees it: the PDDL domain and
//! stream declarations (`pddl/`), the geometric values that flow through the streams (object
//! poses, grasps, configurations, trajectories), the samplers and tests behind each stream,
//! and the plan they produce for the executive.
//!
//! It joins the generic planner to the robot model and the scene. It must never depend on the
//! simulator, drivers or IPC: plans are checked in the simulator by tests, not here.

pub mod heuristic;
pub mod method;
pub mod observe;
pub mod placement;
pub mod plan;
pub mod problem;
pub mod refine;
pub mod sampled;
pub mod skill_actions;
pub mod skill_step;
pub mod solve;
pub mod streams;
pub mod survey;
mod sweep_step;
pub mod values;

/// The domain and stream files, compiled in so the planner process needs no data folder.
pub const DOMAIN_PDDL: &str = include_str!("../pddl/domain.pddl");
pub const STREAM_PDDL: &str = include_str!("../pddl/stream.pddl");
