//! Every integration test of this crate in one binary: one link and one build of the
//! shared support instead of one per file (most of the test build's time on 2 cores).

#[path = "../line_world/mod.rs"]
mod line_world;

mod adaptive;
mod adl;
mod fluents;
mod ipc;
mod landmarks;
mod symbolic;
