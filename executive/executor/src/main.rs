//! orl-executive: runs the plans published on `orl/plan` on the arm and hand (orl-sim's or the
//! Panda's), at 1 kHz, until SIGINT or SIGTERM. `orl-executive bench` measures the loop.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use orl_drivers::sim_client::{SimArm, SimClientConfig, SimGripper};
use orl_executive::executor::LoopConfig;
use orl_executive::node::{NodeConfig, run};
use orl_executive::plan::PlanConfig;
use orl_messages::services::LAUNCHER_HEARTBEAT;
use orl_process::{ProcessArgs, ProcessError, unit_fraction};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// orl-sim, through orl_drivers::sim_client.
    Sim,
    /// The Panda, through orl_drivers::franka (cargo feature `franka`).
    Hardware,
    /// The arm through orl_drivers::franka against franka-sim (PyPI: the FCI served by a
    /// MuJoCo FR3), the hand through orl-sim, which runs with --follow-arm and simulates the
    /// objects and the camera around the measured arm (cargo feature `franka`).
    FrankaSim,
}

/// Executes plans on the arm and hand: Ruckig time parameterisation, a 1 kHz loop through
/// SafeArm, a watchdog on the robot state and the launcher heartbeat.
#[derive(Debug, Parser)]
#[command(name = "orl-executive", version)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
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
    #[arg(long, default_value_t = 0.5, global = true, value_parser = unit_fraction)]
    speed_scale: f64,
    /// Address of the robot's controller (FCI); `--backend hardware` and `franka-sim` need
    /// it.
    #[arg(long, required_if_eq_any([("backend", "hardware"), ("backend", "franka-sim")]))]
    robot_ip: Option<String>,
    /// Network namespace (a name under /var/run/netns) the connection to the robot is opened
    /// in: franka-sim listens on every interface, so `orl hil` keeps it in a namespace of its
    /// own. Empty: none.
    #[arg(long)]
    robot_netns: Option<String>,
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

/// Moves the calling thread (the executive's control thread, which makes the arm) into the
/// network namespace `netns` (none: stays), then connects: the sockets the driver opens live
/// there, and its motion threads, started from this one, share them.
#[cfg(feature = "franka")]
fn in_netns<T>(
    netns: Option<&str>,
    connect: impl FnOnce() -> Result<T, orl_drivers::ArmError>,
) -> Result<T, orl_drivers::ArmError> {
    use std::os::fd::AsRawFd;
    if let Some(name) = netns {
        let backend = |reason: String| orl_drivers::ArmError::Backend {
            reason,
            log: orl_drivers::ControlLog::default(),
        };
        let path = format!("/var/run/netns/{name}");
        let ns = std::fs::File::open(&path)
            .map_err(|e| backend(format!("--robot-netns {name}: opening {path}: {e}")))?;
        // SAFETY: setns on a namespace file we opened moves only the calling thread.
        if unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) } != 0 {
            return Err(backend(format!(
                "--robot-netns {name}: setns({path}): {}",
                std::io::Error::last_os_error()
            )));
        }
    }
    connect()
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    orl_process::run("orl-executive", |stop| execute(cli, stop))
}

fn execute(cli: Cli, stop: &orl_process::StopFlag) -> Result<(), ProcessError> {
    #[cfg(not(feature = "franka"))]
    if cli.backend != Backend::Sim {
        return Err(ProcessError::bad_input(format!(
            "--backend {}: this orl-executive was built without the Franka backend \
             (orl_drivers::franka, cargo feature `franka`); use --backend sim",
            cli.backend
                .to_possible_value()
                .map_or("?".into(), |v| v.get_name().to_owned())
        )));
    }
    // An empty name (a graph's `{robot_netns}` with none given) is none.
    let netns = cli.robot_netns.clone().filter(|n| !n.is_empty());
    if netns.is_some() && cli.backend == Backend::Sim {
        return Err(ProcessError::bad_input(
            "--robot-netns is for the Franka backends (--backend hardware or franka-sim)",
        ));
    }
    if let Some(Command::Bench { duration_s }) = cli.command {
        if cli.backend != Backend::Sim {
            return Err(ProcessError::bad_input(
                "bench runs against orl-sim only (--backend sim)",
            ));
        }
        if cli.lockstep {
            return Err(ProcessError::bad_input(
                "bench runs against orl-sim in real time; drop --lockstep",
            ));
        }
        if let Err(e) = orl_executive::realtime::lock_memory() {
            tracing::warn!("mlockall refused ({e}); page faults may show in the figures");
        }
        let timeout = cli.state_timeout_ms.map(Duration::from_millis);
        let report =
            orl_executive::bench::run(&cli.process.namespace, duration_s, cli.speed_scale, timeout)
                .map_err(|e| ProcessError::failure(format!("bench failed: {e:#}")))?;
        println!("{report}");
        return Ok(());
    }
    let mut plan = PlanConfig::default();
    plan.trajectory.speed_scale = cli.speed_scale;
    plan.trajectory.max_deviation = cli.max_deviation;
    plan.start_tolerance = cli.start_tolerance;
    plan.trajectory
        .validate()
        .map_err(ProcessError::bad_input)?;
    let realtime = !cli.lockstep;
    if realtime {
        match orl_executive::realtime::lock_memory() {
            Ok(()) => tracing::info!("memory locked (mlockall)"),
            Err(e) => tracing::warn!("mlockall refused ({e}); running unlocked"),
        }
    }
    let config = NodeConfig {
        namespace: cli.process.namespace.clone(),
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
    #[cfg(not(feature = "franka"))]
    let _ = netns;
    let result = match (cli.backend, cli.robot_ip) {
        #[cfg(feature = "franka")]
        (Backend::Hardware, Some(ip)) => {
            use orl_drivers::franka::{FrankaArm, FrankaConfig, FrankaGripper};
            let arm_ip = ip.clone();
            run(
                config,
                stop,
                move || {
                    in_netns(netns.as_deref(), || {
                        FrankaArm::connect(&arm_ip, FrankaConfig::default())
                    })
                },
                move || FrankaGripper::connect(&ip, Duration::from_secs(5)),
            )
        }
        #[cfg(feature = "franka")]
        (Backend::FrankaSim, Some(ip)) => {
            use orl_drivers::franka::{FrankaArm, FrankaConfig};
            let sim = SimClientConfig::new(&cli.process.namespace, false);
            run(
                config,
                stop,
                move || {
                    in_netns(netns.as_deref(), || {
                        FrankaArm::connect(&ip, FrankaConfig::simulator())
                    })
                },
                move || SimGripper::connect(&sim),
            )
        }
        _ => {
            let mut sim = SimClientConfig::new(&cli.process.namespace, cli.lockstep);
            if let Some(ms) = cli.state_timeout_ms {
                sim.state_timeout = Duration::from_millis(ms);
            }
            let arm_sim = sim.clone();
            run(
                config,
                stop,
                move || SimArm::connect(&arm_sim),
                move || SimGripper::connect(&sim),
            )
        }
    };
    result.map_err(ProcessError::failure)?;
    tracing::info!("stopped: arm at rest");
    Ok(())
}
