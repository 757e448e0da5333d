//! Every integration test of this crate in one binary: one link and one build of the
//! shared support instead of one per file (most of the test build's time on 2 cores).

#[path = "../common/mod.rs"]
mod common;

mod committed_bundles;
mod dataset;
mod manifest;
mod onnx_models;
mod sub_goal;
