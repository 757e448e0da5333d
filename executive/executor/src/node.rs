//! The `orl-executive` process: the control loop on its own (real-time) thread, the hand on
//! another, and this thread on iceoryx2: it prepares incoming plans, feeds the heartbeat to
//! the watchdog, and publishes what the loop reports.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use orl_drivers::{ArmDriver, ArmError, GripperDriver, GripperError};
use orl_messages::clock::monotonic_ns;
use orl_messages::services::{EXEC_EVENT, JOINT_COMMAND, LAUNCHER_HEARTBEAT, PLAN, ROBOT_STATE};
use orl_messages::{
    ExecEvent, ExecEventKind, ExecFault, FixedString, Ipc, Plan, PlanOutcome, RobotState,
};

use crate::executor::{
    ControlLoop, LoopConfig, LoopEvent, LoopPeer, LoopPorts, Reason, gripper_link, loop_ports,
    serve_gripper,
};
use crate::plan::{PlanConfig, PlanError, prepare};
use crate::realtime::{LOOP_PRIORITY, set_fifo};

/// How the node runs.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub namespace: String,
    pub plan: PlanConfig,
    pub control: LoopConfig,
    /// Ask for SCHED_FIFO on the loop thread.
    pub realtime: bool,
}

/// Errors that end the process.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Ipc(#[from] orl_messages::IpcError),
    #[error("connecting the arm: {0}")]
    Arm(ArmError),
    #[error("connecting the gripper: {0}")]
    Gripper(GripperError),
    #[error("the control thread ended abnormally")]
    LoopPanicked,
    #[error("spawning a thread: {0}")]
    Spawn(std::io::Error),
}

/// Starts the control thread: it builds the arm with `make_arm` there (driver ports stay on
/// the thread that opened them), then runs the loop until [`crate::executor::Shared::stop`].
pub fn spawn_control<A, F>(
    make_arm: F,
    config: LoopConfig,
    ports: LoopPorts,
    realtime: bool,
) -> Result<(JoinHandle<()>, RobotState), NodeError>
where
    A: ArmDriver + 'static,
    F: FnOnce() -> Result<A, ArmError> + Send + 'static,
{
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("orl-control".into())
        .spawn(move || {
            if realtime {
                match set_fifo(LOOP_PRIORITY) {
                    Ok(()) => tracing::info!("control thread runs SCHED_FIFO {LOOP_PRIORITY}"),
                    Err(e) => tracing::warn!(
                        "SCHED_FIFO refused ({e}); the control thread runs at normal priority"
                    ),
                }
            }
            let arm = match make_arm() {
                Ok(a) => a,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            let mut control = ControlLoop::new(arm, config, ports);
            let first = control.arm_mut().read_state();
            let ok = first.is_ok();
            let _ = ready_tx.send(first);
            if !ok {
                return;
            }
            control.run();
            if let Err(e) = control.shutdown() {
                tracing::error!("stopping the arm on shutdown: {e}");
            }
            let (events, records) = control.dropped();
            if events + records > 0 {
                tracing::warn!("rings were full: {events} events and {records} records dropped");
            }
        })
        .map_err(NodeError::Spawn)?;
    match ready_rx.recv() {
        Ok(Ok(state)) => Ok((handle, state)),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(NodeError::Arm(e))
        }
        Err(_) => {
            let _ = handle.join();
            Err(NodeError::LoopPanicked)
        }
    }
}

/// Starts the hand thread: builds the gripper there and serves requests until the loop
/// drops its end.
pub fn spawn_gripper<G, F>(
    make_gripper: F,
) -> Result<(JoinHandle<()>, crate::executor::GripperLink), NodeError>
where
    G: GripperDriver + 'static,
    F: FnOnce() -> Result<G, GripperError> + Send + 'static,
{
    let (link, server) = gripper_link();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("orl-gripper".into())
        .spawn(move || match make_gripper() {
            Ok(g) => {
                let _ = ready_tx.send(Ok(()));
                serve_gripper(g, server);
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e));
            }
        })
        .map_err(NodeError::Spawn)?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok((handle, link)),
        Ok(Err(e)) => Err(NodeError::Gripper(e)),
        Err(_) => Err(NodeError::LoopPanicked),
    }
}

/// The message of an event: what happened and why, cut to the payload's 128 bytes.
fn event_message(event: &LoopEvent) -> FixedString<128> {
    let text = match event.kind {
        ExecEventKind::Started => format!("plan {} started", event.plan),
        ExecEventKind::Finished => format!("plan {} finished", event.plan),
        ExecEventKind::BackedOut => format!(
            "plan {}: {}; backed out along the approach",
            event.plan, event.reason
        ),
        _ if event.plan == 0 => event.reason.to_string(),
        _ if event.reason == Reason::None => format!("plan {}", event.plan),
        _ => format!("plan {}: {}", event.plan, event.reason),
    };
    truncate(&text)
}

fn truncate(s: &str) -> FixedString<128> {
    let mut end = s.len().min(128);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    FixedString::from_text(&s[..end]).unwrap_or_default()
}

/// Index of the action a plan error is about.
fn error_action(e: &PlanError) -> u32 {
    match e {
        PlanError::EmptyPath { action, .. }
        | PlanError::TooManyWaypoints { action, .. }
        | PlanError::FarFromStart { action, .. }
        | PlanError::Path { action, .. }
        | PlanError::Gripper { action, .. } => *action as u32,
        _ => u32::MAX,
    }
}

/// Serves the executive until `stop` (the process's SIGINT/SIGTERM flag) or
/// `peer.shared.stop`: returns once the control thread is done.
pub fn serve(
    config: &NodeConfig,
    mut peer: LoopPeer,
    control: JoinHandle<()>,
    first_state: RobotState,
    stop: &AtomicBool,
) -> Result<(), NodeError> {
    let ipc = Ipc::builder("orl-executive")
        .namespace(&config.namespace)
        .open()?;
    let plans = ipc.subscriber(&PLAN)?;
    let heartbeat = spawn_heartbeat(&config.namespace, Arc::clone(&peer.shared))?;
    let events = ipc.publisher(&EXEC_EVENT)?;
    let states = ipc.publisher(&ROBOT_STATE)?;
    let commands = ipc.publisher(&JOINT_COMMAND)?;
    let mut latest = first_state;
    let mut event_sequence = 0u64;
    tracing::info!(
        "ready: namespace {:?}, speed scale {}, heartbeat {}",
        config.namespace,
        config.plan.trajectory.speed_scale,
        match config.control.heartbeat_deadline {
            Some(d) => format!("required within {} ms", d.as_millis()),
            None => "not required".into(),
        }
    );
    let shared = Arc::clone(&peer.shared);
    let mut publish = |kind: ExecEventKind,
                       action: u32,
                       time_ns: u64,
                       fault: ExecFault,
                       message: FixedString<128>|
     -> Result<(), NodeError> {
        event_sequence += 1;
        match kind {
            ExecEventKind::Failed | ExecEventKind::Watchdog | ExecEventKind::BackedOut => {
                tracing::warn!("{kind:?}: {message}")
            }
            _ => tracing::info!("{kind:?}: {message}"),
        }
        events.send_copy(ExecEvent {
            time_ns,
            sequence: event_sequence,
            kind,
            action_index: action,
            fault,
            message,
        })?;
        Ok(())
    };
    loop {
        if stop.load(Ordering::Relaxed) {
            // The loop brings the arm to rest and ends; the rest follows it out.
            shared.stop.store(true, Ordering::Relaxed);
        }
        let finished = control.is_finished();
        while let Ok(record) = peer.records.pop() {
            latest = record.state;
            states.send_copy(record.state)?;
            if let Some(c) = record.command {
                commands.send_copy(c)?;
            }
        }
        while let Ok(e) = peer.events.pop() {
            publish(
                e.kind,
                e.action,
                e.time_ns,
                e.reason.fault(),
                event_message(&e),
            )?;
        }
        while peer.spent.pop().is_ok() {}
        if finished {
            break;
        }
        if let Some(sample) = plans.receive()? {
            let plan: &Plan = sample.payload();
            if plan.hands_over_at_once() {
                // A skill's turn (its steps come as plans of their own) or a skill found done:
                // the arm has nothing to run and stays where it is.
                tracing::info!(
                    "plan {}: no motion before the skill `{}` ({:?})",
                    plan.sequence,
                    plan.skill.skill.as_str(),
                    plan.outcome
                );
            } else if matches!(
                plan.outcome,
                PlanOutcome::Infeasible | PlanOutcome::TimedOut
            ) {
                // The planner's answer that it found none: the run that asked decides what
                // follows (it may ask again); there is nothing here to run or to refuse.
                tracing::info!(
                    "plan {}: the planner found none ({:?}); nothing to run",
                    plan.sequence,
                    plan.outcome
                );
            } else if shared.busy.load(Ordering::Acquire)
                || peer.plans.slots() < peer.plans.buffer().capacity()
            {
                let message = format!("plan {} refused: another plan is executing", plan.sequence);
                publish(
                    ExecEventKind::Failed,
                    u32::MAX,
                    monotonic_ns(),
                    ExecFault::PlanRefused,
                    truncate(&message),
                )?;
            } else {
                match prepare(plan, &latest.q, &config.plan) {
                    Ok(prepared) => {
                        tracing::info!(
                            "plan {}: {} actions, {:.2} s of motion",
                            prepared.sequence,
                            prepared.actions.len(),
                            prepared.duration_s()
                        );
                        if peer.plans.push(Box::new(prepared)).is_err() {
                            tracing::error!("plan ring full; plan {} dropped", plan.sequence);
                        }
                    }
                    Err(e) => {
                        let message = format!("plan {} refused: {e}", plan.sequence);
                        if message.len() > 128 {
                            tracing::warn!("{message}");
                        }
                        publish(
                            ExecEventKind::Failed,
                            error_action(&e),
                            monotonic_ns(),
                            ExecFault::PlanRefused,
                            truncate(&message),
                        )?;
                    }
                }
            }
            drop(sample);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    shared.stop.store(true, Ordering::Relaxed);
    let _ = heartbeat.join();
    control.join().map_err(|_| NodeError::LoopPanicked)
}

/// Feeds the watchdog from a thread that does nothing else, so preparing a large plan on the
/// serving thread (Ruckig takes hundreds of ms for a long plan) never reads as a silent
/// launcher. It stores the sender's CLOCK_MONOTONIC time of the newest beat: a beat that sat
/// in the buffer is judged by when it was sent, not when it was read.
fn spawn_heartbeat(
    namespace: &str,
    shared: Arc<crate::executor::Shared>,
) -> Result<JoinHandle<()>, NodeError> {
    let namespace = namespace.to_owned();
    let (opened_tx, opened_rx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("heartbeat".into())
        .spawn(move || {
            let opened = Ipc::builder("orl-executive-heartbeat")
                .namespace(&namespace)
                .open()
                .and_then(|ipc| ipc.subscriber(&LAUNCHER_HEARTBEAT).map(|sub| (ipc, sub)));
            let (_ipc, beats) = match opened {
                Ok(ports) => {
                    let _ = opened_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = opened_tx.send(Err(e));
                    return;
                }
            };
            while !shared.stop.load(Ordering::Relaxed) {
                match beats.wait_for_sample(Duration::from_millis(20)) {
                    Ok(Some(sample)) => {
                        let mut sent = sample.payload().time_ns;
                        drop(sample);
                        while let Ok(Some(newer)) = beats.receive() {
                            sent = sent.max(newer.payload().time_ns);
                        }
                        // Never in the future: a beat cannot be fresher than now.
                        let sent = sent.min(monotonic_ns());
                        shared.heartbeat_ns.fetch_max(sent, Ordering::Relaxed);
                    }
                    Ok(None) => {}
                    Err(e) => {
                        tracing::error!(
                            "heartbeat subscriber failed: {e}; the watchdog will stop the arm"
                        );
                        return;
                    }
                }
            }
        })
        .map_err(NodeError::Spawn)?;
    match opened_rx.recv() {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => Err(e.into()),
        Err(_) => Err(NodeError::LoopPanicked),
    }
}

/// Runs the whole node on `make_arm` / `make_gripper` until `stop` (SIGINT or SIGTERM).
pub fn run<A, G, FA, FG>(
    config: NodeConfig,
    stop: &AtomicBool,
    make_arm: FA,
    make_gripper: FG,
) -> Result<(), NodeError>
where
    A: ArmDriver + 'static,
    G: GripperDriver + 'static,
    FA: FnOnce() -> Result<A, ArmError> + Send + 'static,
    FG: FnOnce() -> Result<G, GripperError> + Send + 'static,
{
    let (gripper_thread, link) = spawn_gripper(make_gripper)?;
    let (ports, peer) = loop_ports(Some(link));
    let (control, first) = spawn_control(make_arm, config.control.clone(), ports, config.realtime)?;
    let served = serve(&config, peer, control, first, stop);
    // The loop dropped its gripper end: the hand thread ends after its current motion.
    let _ = gripper_thread.join();
    served
}
