//! orl-sim: serves the simulated Panda cell over iceoryx2 until SIGINT or SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use orl_process::{ProcessArgs, ProcessError};
use orl_sim_server::{ServerConfig, SimServer};

/// Simulated Panda, Franka Hand and in-hand D435, served to the drivers' sim_client backends.
#[derive(Debug, Parser)]
#[command(name = "orl-sim", version)]
struct Cli {
    /// Scenario file (TOML) to build the world from.
    #[arg(long)]
    scenario: PathBuf,
    /// Draw the scene from this seed (object poses per the scenario's ranges); without it the
    /// scenario's nominal scene is used.
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    process: ProcessArgs,
    /// One physics step per received joint command, as fast as the client goes, instead of a
    /// paced 1 kHz real-time loop.
    #[arg(long)]
    lockstep: bool,
    /// Depth frames per second (of simulated time in lock-step); 0 turns the camera off.
    /// Default: 30 in real time; 0 in lock-step, where a frame holds up the physics until it
    /// is rendered (so that every run renders the same frames).
    #[arg(long)]
    depth_rate: Option<f64>,
    /// Real time: ticks (ms) a commanded motion waits for a late command before the arm is
    /// held (which trips the reflex at speed, as on a robot that lost its controller).
    #[arg(long, default_value_t = orl_sim_server::LATE_COMMAND_TICKS)]
    late_command_ticks: u32,
    /// Ray-casting threads of the depth camera (default: every core but one, for physics).
    #[arg(long)]
    render_threads: Option<usize>,
    /// Real time: leave the physics thread at normal priority instead of asking for
    /// SCHED_FIFO (asked by default; refused without privileges, which is logged).
    #[arg(long)]
    no_realtime: bool,
    /// Fault injection for recovery tests: the first N grasps find their object knocked out
    /// from between the fingers as they start to close.
    #[arg(long, default_value_t = 0)]
    knock_grasps: u32,
    /// The simulator's truth for hand-eye calibration tests: the camera mounted off the
    /// scenario's `camera.mount` by x,y,z (m, hand frame) and roll,pitch,yaw (rad, about the
    /// camera's own axes). Only the renderer knows; the stack keeps the scenario's mount.
    #[arg(long, allow_hyphen_values = true)]
    camera_mount_offset: Option<orl_sim_world::MountOffset>,
    /// The arm follows the stack's measured robot state (orl/robot_state) instead of taking
    /// joint commands: another arm is driven (the Franka backend against franka-sim) and
    /// orl-sim simulates the hand, the objects and the camera around it.
    #[arg(long)]
    follow_arm: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    orl_process::run("orl-sim", |stop| serve(cli, stop))
}

fn serve(cli: Cli, stop: &orl_process::StopFlag) -> Result<(), ProcessError> {
    let config = ServerConfig {
        scenario: cli.scenario,
        seed: cli.seed,
        namespace: cli.process.namespace,
        lockstep: cli.lockstep,
        depth_rate_hz: cli
            .depth_rate
            .unwrap_or(if cli.lockstep { 0.0 } else { 30.0 }),
        late_command_ticks: cli.late_command_ticks,
        render_threads: cli
            .render_threads
            .unwrap_or_else(orl_sim_server::default_render_threads),
        realtime_priority: !cli.no_realtime,
        knock_grasps: cli.knock_grasps,
        camera_mount_offset: cli.camera_mount_offset,
        follow_arm: cli.follow_arm,
    };
    let mut server = SimServer::new(config)?;
    let summary = server.run(stop)?;
    let us = |p: f64| {
        summary
            .periods
            .percentile_us(p)
            .map_or("-".to_owned(), |v| v.to_string())
    };
    tracing::info!(
        "stopped after {} steps: {} commands ({} refused), {} followed states, {} reflexes, {} \
         ticks waiting for a late command, {} depth frames ({} dropped); cycle period p50 {} us, \
         p99 {} us, max {} us, {} ticks lost to overruns",
        summary.steps,
        summary.commands,
        summary.refused_commands,
        summary.followed_states,
        summary.reflexes,
        summary.late_command_ticks,
        summary.frames_published,
        summary.frames_dropped,
        us(0.5),
        us(0.99),
        summary.periods.max_ns() / 1000,
        summary.overruns,
    );
    for t in &server.scene().tables {
        let c = t.pose.translation.vector;
        tracing::info!(
            "ground truth: {} at ({:.4}, {:.4}), yaw {:.4} rad",
            t.name,
            c.x,
            c.y,
            t.pose.rotation.euler_angles().2
        );
    }
    for (name, [x, y, z, yaw]) in server.object_poses() {
        tracing::info!(
            "ground truth at the end: {name} at ({x:.4}, {y:.4}, {z:.4}), yaw {yaw:.3} rad"
        );
    }
    Ok(())
}
