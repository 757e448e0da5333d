//! Studies of the skill environments: the scripted demonstrators' success and the bounds of what a
//! bar held by the Panda can do, one study per first argument:
//! - `edge_push_expert`
//! - `retrieve_expert`
//! - `retrieve_reach`
//! - `retrieve_sweep_reach`
//! - `retrieve_sweep_model`
//!
//! `cargo run --profile test -p orl-skill-envs --example env_studies -- <study> [its arguments]`;
//! each study's arguments are in its module's header. One example binary rather than one per
//! study: each linked binary repeats the dependency tree's generic code, which every cold build
//! pays for.

mod edge_push_expert;
mod retrieve_expert;
mod retrieve_reach;
mod retrieve_sweep_model;
mod retrieve_sweep_reach;

const STUDIES: [&str; 5] = [
    "edge_push_expert",
    "retrieve_expert",
    "retrieve_reach",
    "retrieve_sweep_reach",
    "retrieve_sweep_model",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("edge_push_expert") => edge_push_expert::main(args),
        Some("retrieve_expert") => retrieve_expert::main(args),
        Some("retrieve_reach") => retrieve_reach::main(args),
        Some("retrieve_sweep_reach") => retrieve_sweep_reach::main(args),
        Some("retrieve_sweep_model") => retrieve_sweep_model::main(args),
        other => Err(format!("study {other:?}: expected one of {}", STUDIES.join(", ")).into()),
    }
}
