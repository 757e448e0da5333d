//! orl-perception: depth frames in, scene estimates out, until SIGINT or SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use orl_perception_server::{ConfigFile, Overrides, PerceptionServer, ServerConfig};
use orl_process::{ProcessArgs, ProcessError, StopFlag, positive_seconds};
use orl_scenario::Scenario;
use tracing::info;

/// Table plane, edges and objects from the in-hand depth camera, published for the planner
/// and the executive.
#[derive(Debug, Parser)]
#[command(name = "orl-perception", version)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
    /// Frames captured longer ago than this are refused (logged, never used). Default: the
    /// config file's `max_frame_age_ms`, else 100.
    #[arg(long)]
    max_frame_age_ms: Option<u64>,
    /// TOML file with `max_frame_age_ms`, `[pipeline]` (any orl_perception::PerceptionConfig
    /// field) and `[tracker]` (`max_match_distance`, `max_missed_frames`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Scenario file of the cell: its tables' heights bound where the table plane may lie
    /// (the floor around a small table is not the table), unless the config file sets
    /// `table_height_range`.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Scenario overlay (`orl calibrate table --out`) laid over --scenario: the tables'
    /// heights as measured.
    #[arg(long, requires = "scenario")]
    overlay: Option<PathBuf>,
    /// Seconds between throughput log lines.
    #[arg(long, default_value_t = 5.0, value_parser = positive_seconds)]
    report_interval_s: f64,
    /// Lock-step simulation (orl-sim --lockstep): frames carry simulated time, so their age
    /// is measured against the newest ROBOT_STATE time instead of the monotonic clock.
    #[arg(long)]
    lockstep: bool,
    /// Rewrite this PNG with the debug image of a processed frame once per report interval.
    #[arg(long)]
    debug_png: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    orl_process::run("orl-perception", |stop| {
        let config = resolve_config(&cli).map_err(ProcessError::bad_input)?;
        serve(config, stop)
    })
}

fn resolve_config(cli: &Cli) -> Result<ServerConfig, String> {
    let (file, source) = match &cli.config {
        Some(path) => (
            ConfigFile::load(path).map_err(|e| e.to_string())?,
            path.display().to_string(),
        ),
        None => (ConfigFile::default(), "command line".to_owned()),
    };
    let overrides = Overrides {
        namespace: cli.process.namespace.clone(),
        max_frame_age_ms: cli.max_frame_age_ms,
        report_interval: Some(Duration::from_secs_f64(cli.report_interval_s)),
        debug_png: cli.debug_png.clone(),
        lockstep: cli.lockstep,
        table_tops: match &cli.scenario {
            Some(path) => {
                let scenario = Scenario::load_with_overlay(path, cli.overlay.as_deref())
                    .map_err(|e| format!("--scenario {}: {e}", path.display()))?;
                if let Some(overlay) = &scenario.overlay {
                    info!(
                        "table heights as measured in the overlay {}",
                        overlay.display()
                    );
                }
                scenario.nominal().table_tops_above_base()
            }
            None => None,
        },
    };
    ServerConfig::resolve(file, &source, overrides).map_err(|e| e.to_string())
}

fn serve(config: ServerConfig, stop: &StopFlag) -> Result<(), ProcessError> {
    let max_age_ms = config.pipeline.max_frame_age_ns / 1_000_000;
    let lockstep = config.lockstep;
    let mut server = PerceptionServer::new(config)
        .map_err(|e| ProcessError::failure(format!("starting: {e}")))?;
    let (frames, estimates) = server.services();
    info!(
        frames,
        estimates,
        max_frame_age_ms = max_age_ms,
        lockstep,
        "orl-perception ready"
    );
    let summary = server
        .run(stop)
        .map_err(|e| ProcessError::failure(format!("serving: {e}")))?;
    info!(
        published = summary.published,
        skipped = summary.skipped,
        stale = summary.stale,
        failed = summary.failed,
        "orl-perception stopped"
    );
    Ok(())
}
