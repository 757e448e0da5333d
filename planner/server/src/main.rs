//! orl-planner: answers plan requests with plans, over iceoryx2, until SIGINT or SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use orl_domain::method::Method;
use orl_planner_server::{Planner, PlannerConfig, SceneSource, serve};
use orl_process::{ProcessArgs, ProcessError};

/// Plans the requests on orl/plan_request for one scenario and publishes them on orl/plan.
#[derive(Debug, Parser)]
#[command(name = "orl-planner", version)]
struct Cli {
    /// Scenario file (TOML) the requests are planned for.
    #[arg(long)]
    scenario: PathBuf,
    #[command(flatten)]
    process: ProcessArgs,
    /// Where the scene comes from: the scenario drawn with the request's seed, or the latest
    /// scene estimate of orl-perception merged with the scenario.
    #[arg(long, value_enum, default_value_t = SceneSource::Scenario)]
    scene_source: SceneSource,
    /// Longest planning time of a request, s (a request asking for more gets this).
    #[arg(long, default_value_t = 150.0)]
    time_limit: f64,
    /// Oldest scene estimate planned from, s (--scene-source perception).
    #[arg(long, default_value_t = 1.0)]
    max_estimate_age: f64,
    /// How long a request waits for an estimate that young before it is refused, s
    /// (--scene-source perception).
    #[arg(long, default_value_t = 5.0)]
    estimate_wait: f64,
    /// Skill bundle folder whose action joins the domain (repeat, or comma-separate, for
    /// several; an empty value names none); a bundle that cannot be planned with stops the
    /// process at start-up (exit 2), naming its file.
    #[arg(long = "skill")]
    skills: Vec<String>,
    /// Scenario overlay (`orl calibrate table --out`): the tables where they were measured.
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// How skills are grounded: orl (Θ, σ, Observe and refinement: the paper's), hb (the
    /// heuristic baseline: EdgePush pushed toward the nearest side, effects assumed, nothing
    /// observed or refined), sb (uniform samples of each skill's action space, each one's
    /// effect found by simulating it in the skill's rapier cell, then assumed as HB's) or
    /// srl (TAMP without skills; where it finds no plan, each skill tried in turn on each
    /// object it could take, and the task planned again).
    #[arg(long, default_value = "orl")]
    method: Method,
    /// For `orl replay --into planner`: answer each request at once from the newest scene
    /// estimate published before it, judging its age against its own capture time rather
    /// than this machine's clock.
    #[arg(long)]
    lockstep: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    orl_process::run("orl-planner", |stop| {
        let config = PlannerConfig {
            scenario: cli.scenario,
            namespace: cli.process.namespace,
            scene_source: cli.scene_source,
            time_limit_s: cli.time_limit,
            max_estimate_age_s: cli.max_estimate_age,
            estimate_wait_s: cli.estimate_wait,
            // Split here, not by clap: an empty value (a graph's `{skills}` with none) must
            // name no bundle rather than be refused as missing.
            skills: cli
                .skills
                .iter()
                .flat_map(|s| s.split(','))
                .filter(|s| !s.is_empty())
                .map(PathBuf::from)
                .collect(),
            overlay: cli.overlay,
            method: cli.method,
            lockstep: cli.lockstep,
        };
        let summary = Planner::new(config)
            .and_then(|planner| serve(planner, stop))
            .map_err(|e| {
                if e.is_configuration() {
                    ProcessError::bad_input(e)
                } else {
                    ProcessError::failure(e)
                }
            })?;
        tracing::info!(
            "stopped after {} requests, {} solved",
            summary.requests,
            summary.solved
        );
        Ok(())
    })
}
