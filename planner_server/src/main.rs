//! orl-planner: answers plan requests with plans, over iceoryx2, until SIGINT or SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use planner_server::{Planner, PlannerConfig, SceneSource, serve};

/// Plans the requests on orl/plan_request for one scenario and publishes them on orl/plan.
#[derive(Debug, Parser)]
#[command(name = "orl-planner", version)]
struct Cli {
    /// Scenario file (TOML) the requests are planned for.
    #[arg(long)]
    scenario: PathBuf,
    /// iceoryx2 service prefix; every process of one run uses the same.
    #[arg(long, env = "ORL_NAMESPACE", default_value = "")]
    namespace: String,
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
}

fn main() -> ExitCode {
    messages::logging::init_process_logging();
    let cli = Cli::parse();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        if let Err(e) = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed)) {
            tracing::error!("installing the SIGINT/SIGTERM handler: {e}");
            return ExitCode::FAILURE;
        }
    }
    let config = PlannerConfig {
        scenario: cli.scenario,
        namespace: cli.namespace,
        scene_source: cli.scene_source,
        time_limit_s: cli.time_limit,
        max_estimate_age_s: cli.max_estimate_age,
    };
    let result = Planner::new(config).and_then(|planner| serve(planner, &stop));
    match result {
        Ok(summary) => {
            tracing::info!(
                "stopped after {} requests, {} solved",
                summary.requests,
                summary.solved
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("orl-planner: {e}");
            ExitCode::from(if e.is_configuration() { 2 } else { 1 })
        }
    }
}
