//! orl-camera: publishes the in-hand camera's depth frames until SIGINT or SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use orl_capture::fault::{parse_delay_ms, parse_drop_probability, parse_noise_bursts};
use orl_capture::{Backend, CameraConfig, FaultConfig, NoiseBursts, PoseSource, serve};
use orl_process::{ProcessArgs, ProcessError, positive_seconds};

/// Captures depth frames from orl-sim or the D435 and publishes them on orl/depth_frame with
/// the camera pose at capture.
#[derive(Debug, Parser)]
#[command(name = "orl-camera", version)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
    /// The camera: orl-sim's simulated D435, or the RealSense.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// orl-sim runs in lock-step (frames carry simulated time and come only while it steps).
    #[arg(long)]
    lockstep: bool,
    /// Frames published per second, at most (on hardware, the stream's rate).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Where each frame's camera pose comes from (default: the simulator on sim, the measured
    /// joints on hardware).
    #[arg(long, value_enum)]
    pose_source: Option<PoseSource>,
    /// Hand-eye calibration (TOML: translation = [x, y, z], quaternion_xyzw = [x, y, z, w]),
    /// the optical frame in the hand frame.
    #[arg(long)]
    hand_eye: Option<PathBuf>,
    /// Scenario file whose camera mount is the hand-eye transform when --hand-eye is not given.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Serial number of the RealSense to open (--backend hardware; default: the first D400).
    #[arg(long)]
    serial: Option<String>,
    /// The camera is silent, an error, after this long without a frame, ms (default 2,000;
    /// shorter gaps beyond the deadline of orl/depth_frame are logged and waited out).
    #[arg(long)]
    silence_ms: Option<u64>,
    /// Frames older than this are not published, ms (default: the deadline of orl/depth_frame).
    #[arg(long)]
    max_frame_age_ms: Option<u64>,
    /// Longest wait for the first frame at start-up, s.
    #[arg(long, default_value_t = 10.0, value_parser = positive_seconds)]
    connect_timeout: f64,
    /// Fault injection: each frame that would be published is dropped with probability P
    /// (0 <= P < 1; a dropped frame keeps its place in the frame rate).
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_drop_probability)]
    drop_frames: f64,
    /// Fault injection: each frame is published MS ms (1 to 2,000) after it would have been,
    /// its capture time unchanged, to within 2 ms. A frame older than --max-frame-age-ms when
    /// due is counted too old and not published. The queue holds at most fps x MS / 0.9 + 2
    /// frames of 0.8 MB; a frame beyond them is lost.
    #[arg(long, value_name = "MS", value_parser = parse_delay_ms)]
    delay_frames_ms: Option<Duration>,
    /// Fault injection: zero-mean Gaussian noise of SIGMA_M m on every valid depth pixel of the
    /// frames captured in a burst: FOR_S s every EVERY_S s, the first EVERY_S s after the first
    /// frame (FOR_S <= EVERY_S). Pixels without depth stay so, and valid ones stay valid.
    #[arg(long, value_name = "SIGMA_M,EVERY_S,FOR_S", value_parser = parse_noise_bursts)]
    depth_noise_bursts: Option<NoiseBursts>,
    /// Seed of the random draws of --drop-frames and --depth-noise-bursts: a run repeats them.
    #[arg(long, value_name = "N", default_value_t = 0)]
    fault_seed: u64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    orl_process::run("orl-camera", |stop| {
        let mut config = CameraConfig::new(&cli.process.namespace);
        config.backend = cli.backend;
        config.lockstep = cli.lockstep;
        config.fps = cli.fps;
        config.pose_source = cli.pose_source;
        config.hand_eye = cli.hand_eye;
        config.scenario = cli.scenario;
        config.serial = cli.serial;
        config.connect_timeout = Duration::from_secs_f64(cli.connect_timeout);
        if let Some(ms) = cli.silence_ms {
            config.silence_timeout = Duration::from_millis(ms);
        }
        if let Some(ms) = cli.max_frame_age_ms {
            config.max_frame_age = Duration::from_millis(ms);
        }
        config.faults = FaultConfig {
            drop_probability: cli.drop_frames,
            delay: cli.delay_frames_ms,
            noise: cli.depth_noise_bursts,
            seed: cli.fault_seed,
        };
        let faults = config.faults.is_active();
        let s = serve(&config, stop).map_err(|e| {
            if e.is_configuration() {
                ProcessError::bad_input(e)
            } else {
                ProcessError::failure(e)
            }
        })?;
        // The faults' counts only when some were injected: the line stays as it was otherwise.
        let injected = if faults {
            format!(
                "; injected faults: {} dropped, {} delayed ({} lost to a full delay queue, {} \
                 still queued at stop), {} noised",
                s.dropped, s.delayed, s.delay_overflow, s.delay_unsent, s.noised
            )
        } else {
            String::new()
        };
        tracing::info!(
            "stopped: {} frames published, {} too old, {} above the frame rate, {} without an \
             arm state; {} silences past the deadline recovered{injected}",
            s.published,
            s.stale,
            s.skipped,
            s.unposed,
            s.gaps
        );
        Ok(())
    })
}
