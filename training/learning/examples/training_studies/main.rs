//! Retrieve training studies: a SAC run, its checkpoints' success, and where a policy parts from
//! the demonstrator, one per first argument:
//! - `train_retrieve`
//! - `eval_retrieve_checkpoint`
//! - `retrieve_failures`
//!
//! `cargo run --profile test -p orl-training --example training_studies -- <study> [its arguments]`;
//! each study's arguments are in its module's header. One example binary rather than one per
//! study: each linked binary repeats the dependency tree's generic code, which every cold build
//! pays for.

mod eval_retrieve_checkpoint;
mod retrieve_failures;
mod train_retrieve;

const STUDIES: [&str; 3] = [
    "train_retrieve",
    "eval_retrieve_checkpoint",
    "retrieve_failures",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("train_retrieve") => train_retrieve::main(args),
        Some("eval_retrieve_checkpoint") => eval_retrieve_checkpoint::main(args),
        Some("retrieve_failures") => retrieve_failures::main(args),
        other => Err(format!("study {other:?}: expected one of {}", STUDIES.join(", ")).into()),
    }
}
