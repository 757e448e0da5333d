//! The part of the stack a calibration drives: the graph of `processes/calibrate-<backend>.toml`
//! (the executive and orl-camera, and orl-sim on the simulation backend) started and
//! supervised, the launcher's heartbeat beaten from a thread of its own (so that fitting a
//! frame or planning a motion never reads as a hung launcher), joint paths sent to the
//! executive as plans, the measured joints and the camera's frames read back.
//!
//! Every error ends the calibration where it is: nothing is sent to the executive after one.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use orl_launcher::{Graph, Supervisor, SupervisorEvent};
use orl_messages::services::{DEPTH_FRAME, EXEC_EVENT, LAUNCHER_HEARTBEAT, PLAN, ROBOT_STATE};
use orl_messages::{
    DepthFrame, ExecEvent, ExecEventKind, GripperCommand, Ipc, Plan, PlanOutcome, RobotState,
    TopicPublisher, TopicSubscriber,
};

/// Period of the heartbeat (20 Hz; the executive's deadline is 200 ms).
const HEARTBEAT_PERIOD: Duration = Duration::from_millis(50);

/// Beats LAUNCHER_HEARTBEAT until dropped.
struct Heartbeat {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Heartbeat {
    fn start(namespace: &str) -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (stop, namespace) = (Arc::clone(&stop), namespace.to_owned());
            std::thread::Builder::new()
                .name("heartbeat".into())
                .spawn(move || {
                    // iceoryx2 ports stay on the thread that opened them.
                    let opened = Ipc::builder("orl-calibrate-heartbeat")
                        .namespace(&namespace)
                        .open()
                        .and_then(|ipc| ipc.publisher(&LAUNCHER_HEARTBEAT).map(|p| (ipc, p)));
                    let (_ipc, beats) = match opened {
                        Ok(v) => {
                            let _ = ready_tx.send(Ok(()));
                            v
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e.to_string()));
                            return;
                        }
                    };
                    let pid = std::process::id();
                    let mut sequence = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        sequence += 1;
                        let sent = beats.publish_with(|h| {
                            h.time_ns = orl_messages::clock::monotonic_ns();
                            h.sequence = sequence;
                            h.pid = pid;
                            let _ = h.process.set("orl-calibrate");
                        });
                        if let Err(e) = sent {
                            // The executive's watchdog stops the arm on the silence.
                            tracing::error!("heartbeat: {e}; beating stops");
                            return;
                        }
                        std::thread::sleep(HEARTBEAT_PERIOD);
                    }
                })
                .context("starting the heartbeat thread")?
        };
        ready_rx
            .recv()
            .context("the heartbeat thread ended at start-up")?
            .map_err(|e| anyhow::anyhow!("the heartbeat's port: {e}"))?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    fn is_beating(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The running graph and this process's ports into it.
pub struct Stack {
    supervisor: Supervisor,
    heartbeat: Heartbeat,
    plans: TopicPublisher<Plan>,
    events: TopicSubscriber<ExecEvent>,
    robot: TopicSubscriber<RobotState>,
    frames: TopicSubscriber<DepthFrame>,
    latest: Option<RobotState>,
    sequence: u64,
    stop: Arc<AtomicBool>,
    // Dropped last: the ports above belong to its node.
    _ipc: Ipc,
}

/// A frame taken at a station, copied out of shared memory.
pub type OwnedFrame = Box<DepthFrame>;

impl Stack {
    /// Starts `graph` with `values` and waits until every process is ready.
    pub fn start(
        graph: &Graph,
        values: &BTreeMap<String, String>,
        namespace: &str,
        stop: Arc<AtomicBool>,
        ready_timeout: Duration,
    ) -> anyhow::Result<Self> {
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
        // Our ports exist before any child starts: the heartbeat is there when the executive
        // looks for it, and no executive event is published before we subscribe.
        let ipc = Ipc::builder("orl-calibrate").namespace(namespace).open()?;
        let heartbeat = Heartbeat::start(namespace)?;
        let plans = ipc.publisher(&PLAN)?;
        let events = ipc.subscriber(&EXEC_EVENT)?;
        let robot = ipc.subscriber(&ROBOT_STATE)?;
        let frames = ipc.subscriber(&DEPTH_FRAME)?;
        let supervisor = Supervisor::new(graph, values)?;
        let mut stack = Self {
            supervisor,
            heartbeat,
            plans,
            events,
            robot,
            frames,
            latest: None,
            sequence: 0,
            stop,
            _ipc: ipc,
        };
        let start = Instant::now();
        while !stack.supervisor.all_ready() {
            if start.elapsed() > ready_timeout {
                bail!(
                    "the processes of {} were not all ready within {:.0} s",
                    graph.path.display(),
                    ready_timeout.as_secs_f64()
                );
            }
            stack.pump(Duration::from_millis(20))?;
        }
        stack.plans.update_connections()?;
        tracing::info!(
            "every process of {} is ready after {:.1} s",
            graph.path.display(),
            start.elapsed().as_secs_f64()
        );
        Ok(stack)
    }

    /// Supervises for up to `wait`: a process death, a stop signal or a silent heartbeat is
    /// an error.
    pub fn pump(&mut self, wait: Duration) -> anyhow::Result<()> {
        if self.stop.load(Ordering::Relaxed) {
            bail!("interrupted (SIGINT/SIGTERM)");
        }
        if !self.heartbeat.is_beating() {
            bail!("the heartbeat thread stopped (the executive holds the arm)");
        }
        for event in self.supervisor.poll(wait) {
            if let SupervisorEvent::Failed(failure) = event {
                bail!("{failure}");
            }
        }
        while let Some(s) = self.robot.receive()? {
            self.latest = Some(*s.payload());
        }
        Ok(())
    }

    /// The newest measured arm state, waiting up to `timeout` for one after `after_ns`.
    pub fn measured(&mut self, after_ns: u64, timeout: Duration) -> anyhow::Result<RobotState> {
        let start = Instant::now();
        loop {
            self.pump(Duration::from_millis(2))?;
            if let Some(s) = self.latest.filter(|s| s.time_ns > after_ns) {
                return Ok(s);
            }
            if start.elapsed() > timeout {
                bail!(
                    "no arm state on {} within {:.1} s",
                    ROBOT_STATE.name,
                    timeout.as_secs_f64()
                );
            }
        }
    }

    /// Runs `path` (from the measured configuration) on the executive and waits until the
    /// arm is at rest at its end; returns that CLOCK_MONOTONIC time. A refusal, a stop or a
    /// watchdog is an error.
    pub fn move_along(
        &mut self,
        name: &str,
        path: &[[f64; 7]],
        timeout: Duration,
    ) -> anyhow::Result<u64> {
        // Events of earlier plans are not this one's.
        while self.events.receive()?.is_some() {}
        self.sequence += 1;
        let sequence = self.sequence;
        let mut sample = self.plans.loan()?;
        let plan = sample.payload_mut();
        plan.clear();
        plan.push_action(name, &[], path, GripperCommand::default())
            .with_context(|| format!("{name}: the path does not fit in a plan"))?;
        plan.outcome = PlanOutcome::Solved;
        plan.request_sequence = sequence;
        plan.sequence = sequence;
        plan.time_ns = orl_messages::clock::monotonic_ns();
        self.plans.send(sample)?;
        let start = Instant::now();
        loop {
            self.pump(Duration::from_millis(5))?;
            while let Some(e) = self.events.receive()? {
                let message = e.message.as_str();
                match e.kind {
                    ExecEventKind::Finished => return Ok(e.time_ns),
                    ExecEventKind::Failed
                    | ExecEventKind::Stopped
                    | ExecEventKind::Watchdog
                    | ExecEventKind::BackedOut => {
                        bail!("{name}: the executive reported {:?}: {message}", e.kind)
                    }
                    _ => {}
                }
            }
            if start.elapsed() > timeout {
                bail!(
                    "{name}: the executive did not finish within {:.0} s",
                    timeout.as_secs_f64()
                );
            }
        }
    }

    /// The first `count` frames captured after `after_ns`, copied out.
    pub fn frames_after(
        &mut self,
        after_ns: u64,
        count: usize,
        timeout: Duration,
    ) -> anyhow::Result<Vec<OwnedFrame>> {
        let start = Instant::now();
        let mut out = Vec::with_capacity(count);
        while out.len() < count {
            self.pump(Duration::from_millis(2))?;
            while let Some(f) = self.frames.receive()? {
                let frame = f.payload();
                if frame.time_ns > after_ns && out.len() < count {
                    out.push(copy_frame(frame)?);
                }
            }
            if start.elapsed() > timeout {
                bail!(
                    "{} of {count} depth frame(s) on {} within {:.1} s of the arm coming to rest",
                    out.len(),
                    DEPTH_FRAME.name,
                    timeout.as_secs_f64()
                );
            }
        }
        Ok(out)
    }

    /// Stops the graph in reverse order.
    pub fn stop(mut self) {
        let report = self.supervisor.stop();
        for p in &report.processes {
            if p.killed {
                tracing::warn!("{} had to be killed on stop", p.process);
            }
        }
    }
}

/// A frame copied field by field onto the heap (it is about 800 KB: never by value).
fn copy_frame(frame: &DepthFrame) -> anyhow::Result<OwnedFrame> {
    let mut copy = orl_messages::boxed_default::<DepthFrame>();
    copy.time_ns = frame.time_ns;
    copy.sequence = frame.sequence;
    copy.intrinsics = frame.intrinsics;
    copy.depth_unit_m = frame.depth_unit_m;
    copy.camera_pose = frame.camera_pose;
    copy.set_size(frame.width(), frame.height())?;
    copy.pixels_mut().copy_from_slice(frame.pixels());
    Ok(copy)
}
