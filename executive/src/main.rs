//! orl-executive: runs the plans published on `orl/plan` on the arm and hand (orl-sim's or the
//! Panda's), at 1 kHz, until SIGINT or SIGTERM. `orl-executive bench` measures the loop.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use drivers::sim_client::{SimArm, SimClientConfig, SimGripper};
use executive::executor::LoopConfig;
use executive::node::{NodeConfig, run};
use executive::plan::PlanConfig;
use messages::services::LAUNCHER_HEARTBEAT;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// orl-sim, through drivers::sim_client.
    Sim,
    /// The Panda, through drivers::franka (cargo feature `franka`).
    Hardware,
}

/// Executes plans on the arm and hand: Ruckig time parameterisation, a 1 kHz loop through
/// SafeArm, a watchdog on the robot state and the launcher heartbeat.
#[derive(Debug, Parser)]
#[command(name = "orl-executive", version)]
struct Cli {
    /// iceoryx2 service prefix; every process of one run uses the same.
    #[arg(long, env = "ORL_NAMESPACE", default_value = "", global = true)]
    namespace: String,
    /// Which arm and hand to drive.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// orl-sim runs with --lockstep (each command steps it once).
    #[arg(long)]
    lockstep: bool,
    /// Require the launcher heartbeat (orl/launcher/heartbeat, 200 ms deadline); the arm is
    /// stopped when it falls silent.
    #[arg(long)]
    heartbeat: bool,
    /// Fraction of the Panda's velocity, acceleration and jerk limits used, in (0, 1].
    #[arg(long, default_value_t = 0.5, global = true)]
    speed_scale: f64,
    /// Address of the robot's controller (FCI) for `--backend hardware`.
    #[arg(long)]
    robot_ip: Option<String>,
    /// Largest distance of the timed path from the planned polyline, rad.
    #[arg(long, default_value_t = 1e-3)]
    max_deviation: f64,
    /// Largest distance (rad, any joint) of a plan's first waypoint from the measured arm.
    #[arg(long, default_value_t = 0.01)]
    start_tolerance: f64,
    /// Robot-state deadline of the simulator driver, ms (default: the topic's 5 ms). The sim
    /// graph raises it: on a shared machine without real-time priority orl-sim itself stalls
    /// for tens of ms. A Franka keeps its own 1 ms protocol whatever this says.
    #[arg(long, global = true)]
    state_timeout_ms: Option<u64>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Cycle timing over a long continuous motion against orl-sim in real time (start
    /// `orl-sim --scenario ... --namespace NS` first, without --lockstep).
    Bench {
        /// Seconds of motion.
        #[arg(long, default_value_t = 60.0)]
        duration_s: f64,
    },
}

fn main() -> ExitCode {
    messages::logging::init_process_logging();
    let cli = Cli::parse();
    if !(cli.speed_scale > 0.0 && cli.speed_scale <= 1.0) {
        tracing::error!("--speed-scale {} must lie in (0, 1]", cli.speed_scale);
        return ExitCode::from(2);
    }
    #[cfg(not(feature = "franka"))]
    if cli.backend == Backend::Hardware {
        tracing::error!(
            "--backend hardware: this orl-executive was built without the hardware backend \
             (drivers::franka, cargo feature `franka`); use --backend sim"
        );
        return ExitCode::from(2);
    }
    if cli.backend == Backend::Hardware && cli.robot_ip.is_none() {
        tracing::error!("--backend hardware needs --robot-ip ADDRESS");
        return ExitCode::from(2);
    }
    if cli.backend == Backend::Hardware && cli.command.is_some() {
        tracing::error!("bench runs against orl-sim only (--backend sim)");
        return ExitCode::from(2);
    }
    if let Some(Command::Bench { duration_s }) = cli.command {
        if cli.lockstep {
            tracing::error!("bench runs against orl-sim in real time; drop --lockstep");
            return ExitCode::from(2);
        }
        if let Err(e) = executive::realtime::lock_memory() {
            tracing::warn!("mlockall refused ({e}); page faults may show in the figures");
        }
        let timeout = cli.state_timeout_ms.map(Duration::from_millis);
        return match executive::bench::run(&cli.namespace, duration_s, cli.speed_scale, timeout) {
            Ok(report) => {
                println!("{report}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                tracing::error!("bench failed: {e:#}");
                ExitCode::from(1)
            }
        };
    }
    let mut plan = PlanConfig::default();
    plan.trajectory.speed_scale = cli.speed_scale;
    plan.trajectory.max_deviation = cli.max_deviation;
    plan.start_tolerance = cli.start_tolerance;
    if let Err(e) = plan.trajectory.validate() {
        tracing::error!("{e}");
        return ExitCode::from(2);
    }
    let realtime = !cli.lockstep;
    if realtime {
        match executive::realtime::lock_memory() {
            Ok(()) => tracing::info!("memory locked (mlockall)"),
            Err(e) => tracing::warn!("mlockall refused ({e}); running unlocked"),
        }
    }
    let config = NodeConfig {
        namespace: cli.namespace.clone(),
        control: LoopConfig {
            speed_scale: cli.speed_scale,
            heartbeat_deadline: cli.heartbeat.then(|| {
                LAUNCHER_HEARTBEAT
                    .deadline
                    .unwrap_or(Duration::from_millis(200))
            }),
            start_tolerance: cli.start_tolerance,
            ..LoopConfig::default()
        },
        plan,
        realtime,
    };
    let result = match (cli.backend, cli.robot_ip) {
        #[cfg(feature = "franka")]
        (Backend::Hardware, Some(ip)) => {
            use drivers::franka::{FrankaArm, FrankaConfig, FrankaGripper};
            let arm_ip = ip.clone();
            run(
                config,
                move || FrankaArm::connect(&arm_ip, FrankaConfig::default()),
                move || FrankaGripper::connect(&ip, Duration::from_secs(5)),
            )
        }
        _ => {
            let mut sim = SimClientConfig::new(&cli.namespace, cli.lockstep);
            if let Some(ms) = cli.state_timeout_ms {
                sim.state_timeout = Duration::from_millis(ms);
            }
            let arm_sim = sim.clone();
            run(
                config,
                move || SimArm::connect(&arm_sim),
                move || SimGripper::connect(&sim),
            )
        }
    };
    match result {
        Ok(()) => {
            tracing::info!("stopped: arm at rest");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(1)
        }
    }
}
