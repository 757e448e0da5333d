//! Every integration test of this crate in one binary: one link and one build of the
//! shared support instead of one per file (most of the test build's time on 2 cores).

#[path = "../support/mod.rs"]
mod support;

mod determinism;
mod edge_push;
mod retrieve;
