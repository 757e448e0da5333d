//! Every integration test of this crate in one binary: one link and one build of the
//! shared support instead of one per file (most of the test build's time on 2 cores).

#[path = "../common/mod.rs"]
mod common;

mod discriminator;
mod edge_push_pipeline;
mod onnx_parity;
mod orl_train;
mod pipeline;
mod ppo;
mod sac;
