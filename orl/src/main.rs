//! `orl`: the command line of the orl stack.

mod bench_command;
mod calibrate_command;
mod hil_command;
mod pddl_command;
mod plan_command;
mod replay_command;
mod run_command;
mod sim_command;
mod train_command;

use clap::{Parser, Subcommand};

// Passes every call to the system allocator; under `orl pddl --memory-limit` it turns a
// failed allocation into that command's out-of-memory exit code and message.
#[global_allocator]
static ALLOCATOR: pddl_command::LimitedAllocator = pddl_command::LimitedAllocator;

#[derive(Parser)]
#[command(
    name = "orl",
    version,
    about = "ORL-TAMP execution stack for the Franka Panda"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load a scenario, step the simulation under a scripted inspection motion, and write
    /// depth frames from the in-hand camera and the ground truth.
    Sim(sim_command::SimArgs),
    /// Plan a scenario (task and motion) and print the plan with the time spent in search
    /// and in each stream.
    Plan(plan_command::PlanArgs),
    /// Start the process graph of a backend (processes/sim.toml starts orl-sim itself), plan
    /// and execute the scenario's goal, and check it against perception's final estimate.
    /// Exits 0 when the goal was reached, 1 with the reason otherwise.
    Run(run_command::RunArgs),
    /// Replay the recorded inputs of one process (`orl run --record FILE`) into a fresh
    /// instance of it and compare its outputs with the recorded ones; exits 1 on a difference.
    Replay(replay_command::ReplayArgs),
    /// Run a scenario over many seeds through all processes (each an `orl run`) and tally the
    /// outcomes by cause: reports, logs and a summary in out/bench/<scenario>; resumable.
    /// `orl bench report` draws the comparison of the methods from bench folders.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Bench(bench_command::BenchArgs),
    /// Hardware-in-the-loop regression: run a suite's cases (scenarios, seeds, injected
    /// faults) through the stack and judge each run by the suite's expectations; writes
    /// report.md, tracking.png and timing.png. Exits 0 as expected, 1 on a regression, 2 on
    /// bad input.
    Hil(hil_command::HilArgs),
    /// Train a skill and write its bundle: SAC, ONNX export, evaluation, sub-goal data, the
    /// state discriminator, its heatmap, the optimism check and a report.
    Train(train_command::TrainArgs),
    /// Calibrate the cell with the arm and its depth camera alone: `hand-eye` (the camera's
    /// mount, from a sphere on the table) and `table` (the tables' tops and edges, as a
    /// scenario overlay).
    #[command(subcommand)]
    Calibrate(calibrate_command::CalibrateCommand),
    /// Solve a plain PDDL domain and problem with the symbolic planner and write the plan in
    /// the IPC format (as Fast Downward's sas_plan); the exit code says how it ended.
    Pddl(pddl_command::PddlArgs),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_target(false)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        // A planner's outcome is its exit code (solved, unsolvable, out of time or memory).
        Command::Pddl(args) => return pddl_command::run(args),
        Command::Hil(args) => return hil_command::run(args),
        Command::Sim(args) => sim_command::run(args),
        Command::Plan(args) => plan_command::run(args),
        Command::Run(args) => run_command::run(args),
        Command::Replay(args) => replay_command::run(args),
        Command::Bench(args) => bench_command::run(args),
        Command::Train(args) => train_command::run(args),
        Command::Calibrate(command) => calibrate_command::run(command),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
