//! Task and motion planning for orl: a PDDL front end, a grounder, Fast Downward-style
//! heuristic search, and PDDLStream's adaptive algorithm over Rust streams.
//!
//! The data path: [`pddl`] parses domains, problems and stream files into syntax trees;
//! [`ground`] normalises conditions and grounds a task by relaxed reachability; [`search`]
//! finds plans with FF-guided (weighted) A* or greedy search, or with LAMA's lazy greedy
//! search over FF and landmarks (`lama-first`); [`validate`] checks a plan on
//! the lifted domain; [`stream`] holds the sampler interface and the adaptive and incremental
//! algorithms that interleave optimistic planning with calls to samplers and tests.
//!
//! This crate must never depend on the robot model, the simulator, drivers or any learned
//! model: geometry and skills enter only as [`stream::StreamFn`] implementations and opaque
//! [`stream::Value`]s supplied by the caller.

pub mod ground;
pub mod pddl;
pub mod search;
pub mod stream;
pub mod validate;
