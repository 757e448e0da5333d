//! The capture loop: the next frame of the camera backend written straight into a loaned
//! `orl/depth_frame` sample, stamped with the camera pose at capture, and sent unless it is
//! too old or comes sooner than the frame rate asks; then the injected faults, if any
//! ([`crate::fault`]): dropped, noised, or held back in a delay queue.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use orl_drivers::sim_client::{SimCamera, SimClientConfig};
use orl_drivers::{CameraError, DepthCameraDriver};
use orl_messages::services::{DEPTH_FRAME, ROBOT_STATE};
use orl_messages::{DepthFrame, Ipc, Pose, TopicPublisher};
use orl_robot_model::Panda;

use crate::camera_pose::{HandEyeError, camera_pose, load_hand_eye, pose_message};
use crate::fault::{DelayQueue, FaultConfig, FaultError, FaultInjector, Injected, copy_frame};
use crate::state_history::StateHistory;

/// Which camera the process owns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Backend {
    /// orl-sim's in-hand D435 (orl_drivers::sim_client::SimCamera).
    #[default]
    Sim,
    /// The RealSense D435 (orl-realsense, cargo feature `realsense`).
    Hardware,
}

/// Where a frame's camera pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseSource {
    /// The pose the simulator rendered the frame from (sim only).
    Simulator,
    /// Forward kinematics of the measured joints on orl/robot_state nearest the capture time,
    /// composed with the hand-eye transform (the only choice on hardware).
    Measured,
}

/// Settings of the camera process.
#[derive(Debug, Clone)]
pub struct CameraConfig {
    pub namespace: String,
    pub backend: Backend,
    /// orl-sim runs in lock-step: frame times are simulated time, and frames come only while
    /// the simulation is stepped (no age or silence checks then).
    pub lockstep: bool,
    /// Frames published per second, at most.
    pub fps: f64,
    /// `None`: the backend's own (simulator on sim, measured on hardware).
    pub pose_source: Option<PoseSource>,
    /// Hand-eye calibration file; without it, the scenario's camera mount.
    pub hand_eye: Option<PathBuf>,
    pub scenario: Option<PathBuf>,
    /// Serial number of the RealSense to open; `None` takes the first D400 found.
    pub serial: Option<String>,
    /// The camera is silent, an error, after this long without a frame. Shorter gaps, beyond
    /// the topic's deadline, are logged and waited out.
    pub silence_timeout: Duration,
    /// Frames older than this when they come are not published.
    pub max_frame_age: Duration,
    /// Longest wait for the camera to deliver its first frame at start-up.
    pub connect_timeout: Duration,
    /// Largest gap between a frame's capture and the arm state it is posed with.
    pub max_state_gap: Duration,
    /// Faults injected into the published frames (none by default).
    pub faults: FaultConfig,
}

/// Default silence that ends the process: a stream gone, not a late frame. A renderer or a USB
/// transfer that stalls for a few hundred ms recovers by itself, and a restart would only lose
/// more frames; consumers see the gap on the topic's own deadline meanwhile.
pub const SILENCE_LIMIT: Duration = Duration::from_secs(2);

impl CameraConfig {
    /// Defaults: sim, real time, 30 fps, [`SILENCE_LIMIT`], the deadline of orl/depth_frame for
    /// the age of a frame.
    pub fn new(namespace: &str) -> Self {
        let deadline = DEPTH_FRAME.deadline.unwrap_or(Duration::from_millis(100));
        Self {
            namespace: namespace.to_owned(),
            backend: Backend::Sim,
            lockstep: false,
            fps: 30.0,
            pose_source: None,
            hand_eye: None,
            scenario: None,
            serial: None,
            silence_timeout: SILENCE_LIMIT,
            max_frame_age: deadline,
            connect_timeout: Duration::from_secs(10),
            max_state_gap: ROBOT_STATE.deadline.unwrap_or(Duration::from_millis(5)),
            faults: FaultConfig::default(),
        }
    }
}

/// Why orl-camera could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum CameraServerError {
    #[error("--fps {fps}: {reason}")]
    Fps { fps: f64, reason: String },
    #[error(
        "--backend hardware: this orl-camera was built without the RealSense backend; rebuild \
         with `cargo build -p orl-capture --features realsense` (needs librealsense2)"
    )]
    NoRealSense,
    #[error("--pose-source simulator: only --backend sim renders frames from a known pose")]
    SimulatorPoseOnHardware,
    #[error(
        "the measured camera pose needs the hand-eye transform: give --hand-eye FILE or --scenario FILE"
    )]
    NoHandEye,
    #[error(transparent)]
    HandEye(#[from] HandEyeError),
    #[error(transparent)]
    Fault(#[from] FaultError),
    #[error("scenario {path}: {source}")]
    Scenario {
        path: PathBuf,
        source: orl_scenario::ScenarioError,
    },
    #[error("robot description {path}: {source}")]
    Robot {
        path: PathBuf,
        source: Box<orl_robot_model::ModelError>,
    },
    #[error(
        "no depth frame from orl-sim within {seconds:.1} s of start-up: {source} (is orl-sim \
         running with the same --namespace, and with a --depth-rate above 0?)"
    )]
    Connect { seconds: f64, source: CameraError },
    #[error("camera silent: no frame for {ms} ms (limit {limit_ms} ms)")]
    Silent { ms: u128, limit_ms: u128 },
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Ipc(#[from] orl_messages::IpcError),
    #[error("robot state thread: {0}")]
    StateThread(String),
}

impl CameraServerError {
    /// A bad command line or configuration (exit code 2) rather than a failure while running.
    pub fn is_configuration(&self) -> bool {
        matches!(
            self,
            Self::Fps { .. }
                | Self::NoRealSense
                | Self::SimulatorPoseOnHardware
                | Self::NoHandEye
                | Self::HandEye(_)
                | Self::Fault(_)
                | Self::Scenario { .. }
                | Self::Robot { .. }
        )
    }
}

/// A camera backend as the capture loop needs it.
pub trait CaptureDevice: DepthCameraDriver {
    /// The pose the backend itself knows for the last frame (only a simulator does).
    fn reported_pose(&self) -> Option<Pose> {
        None
    }
}

impl CaptureDevice for SimCamera {
    fn reported_pose(&self) -> Option<Pose> {
        Some(self.camera_pose())
    }
}

/// What a run published and why it left frames out.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CaptureSummary {
    pub published: u64,
    /// Older than `max_frame_age` when they came.
    pub stale: u64,
    /// Sooner than the frame rate allows.
    pub skipped: u64,
    /// No arm state near the capture time.
    pub unposed: u64,
    /// Silences beyond the topic's deadline that the camera recovered from.
    pub gaps: u64,
    /// Dropped by `--drop-frames`.
    pub dropped: u64,
    /// Put in the delay queue (then published, or counted stale when too old by their turn).
    pub delayed: u64,
    /// Lost because the delay queue was full.
    pub delay_overflow: u64,
    /// Still in the delay queue at stop, never published.
    pub delay_unsent: u64,
    /// Given depth noise (whether or not published later).
    pub noised: u64,
}

/// The measured arm states, recorded on a thread of their own (the capture loop blocks on
/// the camera, and orl/robot_state comes at 1 kHz into a 4-sample buffer).
struct StateRecorder {
    history: Arc<Mutex<StateHistory>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<(), String>>>,
}

impl StateRecorder {
    fn spawn(namespace: &str) -> Result<Self, CameraServerError> {
        let history = Arc::new(Mutex::new(StateHistory::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (history, stop, namespace) = (
                Arc::clone(&history),
                Arc::clone(&stop),
                namespace.to_owned(),
            );
            std::thread::Builder::new()
                .name("robot-states".into())
                .spawn(move || {
                    // iceoryx2 ports stay on the thread that opened them.
                    let opened = Ipc::builder("orl-camera-states")
                        .namespace(&namespace)
                        .open()
                        .and_then(|ipc| ipc.subscriber(&ROBOT_STATE).map(|s| (ipc, s)));
                    let (_ipc, states) = match opened {
                        Ok(v) => {
                            let _ = ready_tx.send(Ok(()));
                            v
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e.to_string()));
                            return Ok(());
                        }
                    };
                    while !stop.load(Ordering::Relaxed) {
                        let first = states
                            .wait_for_sample(Duration::from_millis(50))
                            .map_err(|e| e.to_string())?;
                        let Some(first) = first else { continue };
                        let mut h = history.lock().map_err(|e| e.to_string())?;
                        h.push(*first.payload());
                        drop(first);
                        while let Some(s) = states.receive().map_err(|e| e.to_string())? {
                            h.push(*s.payload());
                        }
                    }
                    Ok(())
                })
                .map_err(|e| CameraServerError::StateThread(e.to_string()))?
        };
        ready_rx
            .recv()
            .map_err(|e| CameraServerError::StateThread(e.to_string()))?
            .map_err(CameraServerError::StateThread)?;
        Ok(Self {
            history,
            stop,
            thread: Some(thread),
        })
    }

    /// The joints nearest `time_ns`; an error if the thread died.
    fn nearest_q(
        &mut self,
        time_ns: u64,
        max_gap_ns: u64,
    ) -> Result<Option<[f64; 7]>, CameraServerError> {
        if self.thread.as_ref().is_some_and(JoinHandle::is_finished) {
            let reason = match self.thread.take().map(JoinHandle::join) {
                Some(Ok(Err(e))) => e,
                _ => "stopped".into(),
            };
            return Err(CameraServerError::StateThread(reason));
        }
        let h = self
            .history
            .lock()
            .map_err(|e| CameraServerError::StateThread(e.to_string()))?;
        Ok(h.nearest(time_ns, max_gap_ns).map(|s| s.q))
    }
}

impl Drop for StateRecorder {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// How each frame gets its pose.
enum FramePose {
    Simulator,
    Measured {
        recorder: StateRecorder,
        panda: Box<Panda>,
        hand_eye: Isometry3<f64>,
    },
}

fn check_fps(fps: f64) -> Result<(), CameraServerError> {
    let deadline = DEPTH_FRAME.deadline.unwrap_or(Duration::from_millis(100));
    if !fps.is_finite() || fps <= 0.0 || fps > 90.0 {
        return Err(CameraServerError::Fps {
            fps,
            reason: "must be above 0 and at most 90 (the D435's fastest depth mode)".into(),
        });
    }
    if 1.0 / fps >= deadline.as_secs_f64() {
        return Err(CameraServerError::Fps {
            fps,
            reason: format!(
                "a frame every {:.0} ms misses the {} ms deadline of {}",
                1e3 / fps,
                deadline.as_millis(),
                DEPTH_FRAME.name
            ),
        });
    }
    Ok(())
}

/// The hand-eye transform and the robot model of a measured pose.
fn measured_pose_model(
    config: &CameraConfig,
) -> Result<(Isometry3<f64>, Panda), CameraServerError> {
    let scenario = match &config.scenario {
        Some(path) => Some(orl_scenario::Scenario::load(path).map_err(|source| {
            CameraServerError::Scenario {
                path: path.clone(),
                source,
            }
        })?),
        None => None,
    };
    let hand_eye = match (&config.hand_eye, &scenario) {
        (Some(path), _) => load_hand_eye(path)?,
        (None, Some(s)) => s.camera.mount.isometry(),
        (None, None) => return Err(CameraServerError::NoHandEye),
    };
    let urdf = scenario.as_ref().and_then(|s| s.nominal().robot.urdf);
    let panda = match urdf {
        Some(path) => Panda::from_urdf_file(&path).map_err(|source| CameraServerError::Robot {
            path,
            source: Box::new(source),
        })?,
        None => Panda::new(),
    };
    Ok((hand_eye, panda))
}

/// Checks the settings and opens what the frames' poses need.
fn frame_pose(config: &CameraConfig) -> Result<FramePose, CameraServerError> {
    let source = match (config.backend, config.pose_source) {
        (Backend::Hardware, Some(PoseSource::Simulator)) => {
            return Err(CameraServerError::SimulatorPoseOnHardware);
        }
        (Backend::Hardware, _) => PoseSource::Measured,
        (Backend::Sim, source) => source.unwrap_or(PoseSource::Simulator),
    };
    Ok(match source {
        PoseSource::Simulator => FramePose::Simulator,
        PoseSource::Measured => {
            let (hand_eye, panda) = measured_pose_model(config)?;
            FramePose::Measured {
                recorder: StateRecorder::spawn(&config.namespace)?,
                panda: Box::new(panda),
                hand_eye,
            }
        }
    })
}

/// How long the backend waits for a frame before handing control back to the loop: short, so
/// that the stop flag and the silence limit are looked at often, and shorter still with a
/// delay queue, whose frames are published by the loop between waits.
fn frame_timeout(config: &CameraConfig) -> Duration {
    let wait = config.silence_timeout.min(Duration::from_millis(100));
    if config.faults.delay.is_some() {
        wait.min(DELAY_POLL)
    } else {
        wait
    }
}

/// Longest a due delayed frame waits for the loop: the error of `--delay-frames-ms`.
const DELAY_POLL: Duration = Duration::from_millis(2);

/// Frames may come this much sooner than 1 / fps: a jittery 30 fps source stays at 30.
const RATE_SLACK: f64 = 0.9;

/// Connects to orl-sim's camera, retrying until its first frame or `connect_timeout`.
fn connect_sim(config: &CameraConfig, stop: &AtomicBool) -> Result<SimCamera, CameraServerError> {
    let mut sim = SimClientConfig::new(&config.namespace, config.lockstep);
    sim.frame_timeout = frame_timeout(config);
    sim.connect_timeout = Duration::from_millis(500);
    let start = Instant::now();
    loop {
        match SimCamera::connect(&sim) {
            Ok(camera) => return Ok(camera),
            Err(e) if start.elapsed() >= config.connect_timeout || stop.load(Ordering::Relaxed) => {
                return Err(CameraServerError::Connect {
                    seconds: start.elapsed().as_secs_f64(),
                    source: e,
                });
            }
            Err(_) => {}
        }
    }
}

/// Runs orl-camera until `stop` is set (by SIGINT/SIGTERM).
pub fn serve(
    config: &CameraConfig,
    stop: &AtomicBool,
) -> Result<CaptureSummary, CameraServerError> {
    check_fps(config.fps)?;
    config.faults.check()?;
    match config.backend {
        Backend::Sim => {
            let pose = frame_pose(config)?;
            let mut camera = connect_sim(config, stop)?;
            capture(&mut camera, config, pose, stop)
        }
        Backend::Hardware => {
            if config.pose_source == Some(PoseSource::Simulator) {
                return Err(CameraServerError::SimulatorPoseOnHardware);
            }
            serve_hardware(config, stop)
        }
    }
}

#[cfg(not(feature = "realsense"))]
fn serve_hardware(
    config: &CameraConfig,
    _stop: &AtomicBool,
) -> Result<CaptureSummary, CameraServerError> {
    // The settings are still checked, so that a bad --hand-eye is reported as such.
    measured_pose_model(config)?;
    Err(CameraServerError::NoRealSense)
}

#[cfg(feature = "realsense")]
impl CaptureDevice for orl_realsense::RealSenseCamera {}

#[cfg(feature = "realsense")]
fn serve_hardware(
    config: &CameraConfig,
    stop: &AtomicBool,
) -> Result<CaptureSummary, CameraServerError> {
    use orl_realsense::{FRAME_RATES, RealSenseCamera, RealSenseConfig};
    let fps = config.fps.round() as u32;
    if fps as f64 != config.fps || !FRAME_RATES.contains(&fps) {
        return Err(CameraServerError::Fps {
            fps: config.fps,
            reason: format!("the D435 streams 848 x 480 at one of {FRAME_RATES:?} fps"),
        });
    }
    let pose = frame_pose(config)?;
    let mut camera = RealSenseCamera::open(&RealSenseConfig {
        serial: config.serial.clone(),
        fps,
        frame_timeout: frame_timeout(config),
    })?;
    capture(&mut camera, config, pose, stop)
}

/// Logs a repeated problem at most once a second.
#[derive(Debug, Default)]
struct Throttled {
    last: Option<Instant>,
}

impl Throttled {
    fn ready(&mut self) -> bool {
        let due = self
            .last
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
        if due {
            self.last = Some(Instant::now());
        }
        due
    }
}

/// Publishes the frames of `camera` until `stop`.
fn capture<C: CaptureDevice>(
    camera: &mut C,
    config: &CameraConfig,
    mut pose: FramePose,
    stop: &AtomicBool,
) -> Result<CaptureSummary, CameraServerError> {
    let ipc = Ipc::builder("orl-camera")
        .namespace(&config.namespace)
        .open()?;
    let frames = ipc.publisher(&DEPTH_FRAME)?;
    let (w, h) = camera.resolution();
    // The rate gate lets a frame through at most this often.
    let max_rate_hz = config.fps / RATE_SLACK;
    // No fault, no injector and no queue: the loop is the plain one, nothing drawn or copied.
    let mut faults = None;
    if config.faults.is_active() {
        tracing::info!("fault injection: {}", config.faults.describe(max_rate_hz));
        faults = Some(FaultInjector::new(&config.faults));
    }
    let mut delayed = config
        .faults
        .delay
        .map(|d| DelayQueue::for_rate(d, max_rate_hz));
    if let Some(d) = config.faults.delay
        && !config.lockstep
        && d >= config.max_frame_age
    {
        tracing::warn!(
            "--delay-frames-ms {} is not below the frame age limit of {} ms: every delayed \
             frame will be too old and none published",
            d.as_millis(),
            config.max_frame_age.as_millis()
        );
    }
    tracing::info!(
        "ready: publishing {w} x {h} depth frames on {:?} at up to {} fps, poses from {}",
        frames.service(),
        config.fps,
        match pose {
            FramePose::Simulator => "the simulator",
            FramePose::Measured { .. } => "measured joints and the hand-eye transform",
        }
    );
    let min_interval_ns = (RATE_SLACK * 1e9 / config.fps) as u64;
    let max_age_ns = config.max_frame_age.as_nanos() as u64;
    let max_gap_ns = config.max_state_gap.as_nanos() as u64;
    let mut summary = CaptureSummary::default();
    let mut last_frame = Instant::now();
    // A gap beyond the topic's deadline is logged once, and its end.
    let late_after = DEPTH_FRAME.deadline.unwrap_or(Duration::from_millis(100));
    let mut gap_logged = false;
    let mut last_published: Option<u64> = None;
    let (mut warn_stale, mut warn_unposed) = (Throttled::default(), Throttled::default());
    let due = DueFrames {
        frames: &frames,
        check_age: !config.lockstep,
        max_age_ns,
    };
    while !stop.load(Ordering::Relaxed) {
        if let Some(queue) = &mut delayed {
            due.publish(queue, &mut summary, &mut warn_stale)?;
        }
        // With a delay queue, frames are captured into its storage and published from there.
        let mut loaned = None;
        let frame: &mut DepthFrame = match &mut delayed {
            Some(queue) => queue.capture_slot(),
            None => loaned.insert(frames.loan()?).payload_mut(),
        };
        match camera.next_frame(frame) {
            Ok(()) => {
                if gap_logged {
                    tracing::info!(
                        "frames again after {:.0} ms of silence",
                        last_frame.elapsed().as_secs_f64() * 1e3
                    );
                    gap_logged = false;
                    summary.gaps += 1;
                }
                last_frame = Instant::now();
            }
            Err(CameraError::Timeout { .. }) => {
                // In lock-step frames come only while the simulation is stepped.
                let silent = last_frame.elapsed();
                if !config.lockstep && silent > config.silence_timeout {
                    return Err(CameraServerError::Silent {
                        ms: silent.as_millis(),
                        limit_ms: config.silence_timeout.as_millis(),
                    });
                }
                if !config.lockstep && !gap_logged && silent > late_after {
                    tracing::warn!(
                        "no frame for {:.0} ms (deadline {} ms); waiting up to {} ms",
                        silent.as_secs_f64() * 1e3,
                        late_after.as_millis(),
                        config.silence_timeout.as_millis()
                    );
                    gap_logged = true;
                }
                continue;
            }
            Err(e) => return Err(e.into()),
        }
        if !config.lockstep {
            let age = orl_messages::clock::monotonic_ns().saturating_sub(frame.time_ns);
            if age > max_age_ns {
                summary.stale += 1;
                if warn_stale.ready() {
                    tracing::warn!(
                        "frame {} is {:.1} ms old, beyond {:.0} ms: not published ({} so far)",
                        frame.sequence,
                        age as f64 * 1e-6,
                        max_age_ns as f64 * 1e-6,
                        summary.stale
                    );
                }
                continue;
            }
        }
        if last_published.is_some_and(|t| frame.time_ns < t.saturating_add(min_interval_ns)) {
            summary.skipped += 1;
            continue;
        }
        let posed = match &mut pose {
            FramePose::Simulator => camera.reported_pose(),
            FramePose::Measured {
                recorder,
                panda,
                hand_eye,
            } => recorder
                .nearest_q(frame.time_ns, max_gap_ns)?
                .map(|q| pose_message(&camera_pose(panda, &q, hand_eye))),
        };
        let Some(camera_pose) = posed else {
            summary.unposed += 1;
            if warn_unposed.ready() {
                tracing::warn!(
                    "frame {}: no arm state on orl/robot_state within {:.1} ms of its capture: \
                     not published ({} so far)",
                    frame.sequence,
                    max_gap_ns as f64 * 1e-6,
                    summary.unposed
                );
            }
            continue;
        };
        frame.camera_pose = camera_pose;
        // A dropped frame holds its place in the rate gate, as a frame lost on the wire does:
        // the next one is not let through early in its stead.
        last_published = Some(frame.time_ns);
        match faults.as_mut().map(|f| f.apply(frame)) {
            Some(Injected::Dropped) => {
                summary.dropped += 1;
                continue;
            }
            Some(Injected::Noised) => summary.noised += 1,
            Some(Injected::Untouched) | None => {}
        }
        if let Some(sample) = loaned {
            frames.send(sample)?;
            summary.published += 1;
        } else if let Some(queue) = &mut delayed {
            if queue.push(orl_messages::clock::monotonic_ns()) {
                summary.delayed += 1;
            } else {
                summary.delay_overflow += 1;
            }
        }
    }
    if let Some(queue) = &delayed {
        summary.delay_unsent = queue.len() as u64;
    }
    Ok(summary)
}

/// Publishes the frames of a delay queue that are due.
struct DueFrames<'a> {
    frames: &'a TopicPublisher<DepthFrame>,
    check_age: bool,
    max_age_ns: u64,
}

impl DueFrames<'_> {
    /// Every frame due now, oldest first. The age limit applies here, at publication: a frame
    /// delayed past `max_frame_age` is counted stale and not published, as a late USB frame is.
    fn publish(
        &self,
        queue: &mut DelayQueue,
        summary: &mut CaptureSummary,
        warn_stale: &mut Throttled,
    ) -> Result<(), CameraServerError> {
        let now = orl_messages::clock::monotonic_ns();
        while let Some(frame) = queue.pop_due(now) {
            let sent = self.publish_one(&frame, now, summary, warn_stale);
            queue.recycle(frame);
            sent?;
        }
        Ok(())
    }

    fn publish_one(
        &self,
        frame: &DepthFrame,
        now: u64,
        summary: &mut CaptureSummary,
        warn_stale: &mut Throttled,
    ) -> Result<(), CameraServerError> {
        let age = now.saturating_sub(frame.time_ns);
        if self.check_age && age > self.max_age_ns {
            summary.stale += 1;
            if warn_stale.ready() {
                tracing::warn!(
                    "delayed frame {} is {:.1} ms old when due, beyond {:.0} ms: not published \
                     ({} too old so far)",
                    frame.sequence,
                    age as f64 * 1e-6,
                    self.max_age_ns as f64 * 1e-6,
                    summary.stale
                );
            }
            return Ok(());
        }
        let mut sample = self.frames.loan()?;
        copy_frame(sample.payload_mut(), frame).map_err(|e| CameraError::ModeTooLarge {
            width: e.width,
            height: e.height,
        })?;
        self.frames.send(sample)?;
        summary.published += 1;
        Ok(())
    }
}
