//! Runs a graph: starts its processes in order, each once the previous one is ready, restarts
//! them per policy, reports which one died and how, and stops them in reverse order.
//!
//! The supervisor is a state machine driven by [`Supervisor::poll`], so that its owner (the
//! `orl run` loop) keeps publishing its heartbeat while processes start, die and restart.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;

use crate::child::{self, ChildEvent, ExitDescription, LogTail, SpawnRequest};
use crate::graph::{Graph, ProcessSpec, RestartPolicy, expand, resolve_binary};

/// Why a run cannot go on; every variant names the process.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProcessFailure {
    #[error("{process}: binary {binary:?} found neither next to {beside} nor on PATH")]
    NotFound {
        process: String,
        binary: String,
        beside: String,
    },
    #[error("{process}: {message}")]
    BadArgument { process: String, message: String },
    #[error("{process}: cannot start {path}: {reason}")]
    Spawn {
        process: String,
        path: PathBuf,
        reason: String,
    },
    #[error(
        "{process} did not log its ready line ({ready:?}) within {timeout:?}{}",
        last_lines_note(last_lines)
    )]
    NotReady {
        process: String,
        ready: String,
        timeout: Duration,
        last_lines: Vec<String>,
    },
    #[error(
        "{process} died ({status}){}{}",
        restarts_note(*restarts),
        last_lines_note(last_lines)
    )]
    Died {
        process: String,
        status: ExitDescription,
        /// Restarts used before this, final, death.
        restarts: u32,
        last_lines: Vec<String>,
    },
}

fn restarts_note(restarts: u32) -> String {
    match restarts {
        0 => String::new(),
        1 => " after 1 restart".into(),
        n => format!(" after {n} restarts"),
    }
}

fn last_lines_note(lines: &[String]) -> String {
    if lines.is_empty() {
        "; it wrote nothing".into()
    } else {
        format!("; its last lines:\n  {}", lines.join("\n  "))
    }
}

impl ProcessFailure {
    /// The process concerned.
    pub fn process(&self) -> &str {
        match self {
            ProcessFailure::NotFound { process, .. }
            | ProcessFailure::BadArgument { process, .. }
            | ProcessFailure::Spawn { process, .. }
            | ProcessFailure::NotReady { process, .. }
            | ProcessFailure::Died { process, .. } => process,
        }
    }
}

/// What happens after a process exited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AfterExit {
    /// Restart number `attempt` (from 1) follows after `after`.
    Restart { attempt: u32, after: Duration },
    /// Nothing: the process may die without failing the run.
    Gone,
    /// The run fails (see [`Supervisor::failure`]).
    RunFails,
}

/// What [`Supervisor::poll`] saw.
#[derive(Debug, Clone, PartialEq)]
pub enum SupervisorEvent {
    Started {
        process: String,
        pid: u32,
        /// 0 for the first start.
        restart: u32,
    },
    Ready {
        process: String,
        /// Since its start.
        after: Duration,
    },
    Exited {
        process: String,
        status: ExitDescription,
        next: AfterExit,
    },
    /// The run cannot go on; poll reports this once.
    Failed(ProcessFailure),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    /// Not started yet (waits for the processes before it).
    Pending,
    Starting {
        pid: u32,
        since: Instant,
    },
    Running {
        pid: u32,
        /// When it logged its ready line.
        since: Instant,
    },
    /// Exited; restarts at `at`.
    Backoff {
        at: Instant,
    },
    /// Exited for good.
    Exited(ExitDescription),
}

struct Slot {
    spec: ProcessSpec,
    path: PathBuf,
    args: Vec<String>,
    state: State,
    generation: u64,
    restarts: u32,
    tail: LogTail,
}

/// How one process ended when the graph was stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct StopOutcome {
    pub process: String,
    /// `None` when it was not running any more.
    pub status: Option<ExitDescription>,
    /// True when it ignored SIGTERM for the grace period and got SIGKILL.
    pub killed: bool,
}

/// What [`Supervisor::stop`] did, in stop order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StopReport {
    pub processes: Vec<StopOutcome>,
    /// Dead iceoryx2 nodes removed because some process ended by a signal.
    pub cleaned_nodes: usize,
}

/// The running graph.
pub struct Supervisor {
    slots: Vec<Slot>,
    stop_grace: Duration,
    events_tx: Sender<ChildEvent>,
    events_rx: Receiver<ChildEvent>,
    failure: Option<ProcessFailure>,
    failure_reported: bool,
    /// Some process ended by a signal: its shared memory may be stale.
    signal_deaths: bool,
    stopped: bool,
    /// The graph's `nice` values apply: the host refuses SCHED_FIFO, so the 1 kHz loops
    /// run at normal priority and the batch processes give way to them by weight.
    nice_applies: bool,
}

impl Supervisor {
    /// Resolves every binary and expands every argument with `values` (`scenario`, `seed`,
    /// `namespace`, `backend`); nothing is started when any of them is wrong.
    pub fn new(graph: &Graph, values: &BTreeMap<String, String>) -> Result<Self, ProcessFailure> {
        let beside = std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(|d| d.display().to_string()))
            .unwrap_or_else(|| "the current executable".into());
        let mut slots = Vec::new();
        for spec in &graph.processes {
            let path = resolve_binary(&spec.binary).ok_or_else(|| ProcessFailure::NotFound {
                process: spec.name.clone(),
                binary: spec.binary.clone(),
                beside: beside.clone(),
            })?;
            let args = spec
                .args
                .iter()
                .map(|a| expand(a, values))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|message| ProcessFailure::BadArgument {
                    process: spec.name.clone(),
                    message: format!("{}: {message}", graph.path.display()),
                })?;
            slots.push(Slot {
                spec: spec.clone(),
                path,
                args,
                state: State::Pending,
                generation: 0,
                restarts: 0,
                tail: LogTail::default(),
            });
        }
        let (events_tx, events_rx) = mpsc::channel();
        let nice_applies = !orl_process::scheduling::fifo_permitted();
        if slots.iter().any(|s| s.spec.nice != 0) {
            if nice_applies {
                tracing::info!(
                    "SCHED_FIFO is refused here: the graph's nice values apply, so the batch \
                     processes give way to the 1 kHz loops"
                );
            } else {
                tracing::info!(
                    "SCHED_FIFO is allowed here: the 1 kHz loops preempt the rest, and the \
                     graph's nice values are not applied (they would only let other programs \
                     starve perception and the planner)"
                );
            }
        }
        Ok(Supervisor {
            nice_applies,
            slots,
            stop_grace: graph.stop_grace,
            events_tx,
            events_rx,
            failure: None,
            failure_reported: false,
            signal_deaths: false,
            stopped: false,
        })
    }

    /// Whether the graph's `nice` values apply to the processes started from now on:
    /// decided in [`Supervisor::new`] by whether the host allows SCHED_FIFO.
    pub fn nice_applies(&self) -> bool {
        self.nice_applies
    }

    /// Overrides that decision (a lab that wants the weights whatever the host allows; tests).
    pub fn set_nice_applies(&mut self, applies: bool) {
        self.nice_applies = applies;
    }

    /// Starts what is due, handles readiness, exits and restarts, waiting up to `wait` for the
    /// first child event. Call it often (the heartbeat loop calls it every period).
    pub fn poll(&mut self, wait: Duration) -> Vec<SupervisorEvent> {
        let mut out = Vec::new();
        if self.stopped {
            return out;
        }
        self.advance(&mut out);
        let first = match self.events_rx.recv_timeout(wait.min(self.next_timer())) {
            Ok(e) => Some(e),
            Err(RecvTimeoutError::Timeout) => None,
            // We hold a sender ourselves.
            Err(RecvTimeoutError::Disconnected) => unreachable!("the supervisor holds a sender"),
        };
        let mut events: Vec<ChildEvent> = first.into_iter().collect();
        events.extend(self.events_rx.try_iter());
        for event in events {
            self.handle(event, &mut out);
        }
        self.advance(&mut out);
        if let Some(f) = &self.failure
            && !self.failure_reported
        {
            self.failure_reported = true;
            out.push(SupervisorEvent::Failed(f.clone()));
        }
        out
    }

    /// Polls until every process is ready, or fails with the first failure or when `timeout`
    /// passes (then naming the process still starting).
    pub fn wait_ready(
        &mut self,
        timeout: Duration,
    ) -> Result<Vec<SupervisorEvent>, ProcessFailure> {
        let start = Instant::now();
        let mut events = Vec::new();
        while !self.all_ready() {
            if let Some(f) = &self.failure {
                return Err(f.clone());
            }
            if start.elapsed() > timeout {
                let process = self
                    .slots
                    .iter()
                    .find(|s| !matches!(s.state, State::Running { .. }))
                    .map_or_else(String::new, |s| s.spec.name.clone());
                let last_lines = self.recent_lines(&process);
                let ready = self.process_ready_line(&process);
                return Err(ProcessFailure::NotReady {
                    process,
                    ready,
                    timeout,
                    last_lines,
                });
            }
            events.extend(self.poll(Duration::from_millis(20)));
        }
        Ok(events)
    }

    fn process_ready_line(&self, name: &str) -> String {
        self.slots
            .iter()
            .find(|s| s.spec.name == name)
            .map_or_else(String::new, |s| s.spec.ready.clone())
    }

    /// True once every process has logged its ready line and none is restarting.
    pub fn all_ready(&self) -> bool {
        self.failure.is_none()
            && self.slots.iter().all(|s| {
                matches!(s.state, State::Running { .. })
                    || (matches!(s.state, State::Exited(_)) && !s.spec.fails_run)
            })
    }

    /// The failure that ends the run, if any.
    pub fn failure(&self) -> Option<&ProcessFailure> {
        self.failure.as_ref()
    }

    /// The pid (and process group) of a running or starting process.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.slots
            .iter()
            .find(|s| s.spec.name == name)
            .and_then(|s| match s.state {
                State::Starting { pid, .. } | State::Running { pid, .. } => Some(pid),
                _ => None,
            })
    }

    /// Restarts used so far by a process.
    pub fn restarts(&self, name: &str) -> Option<u32> {
        self.slots
            .iter()
            .find(|s| s.spec.name == name)
            .map(|s| s.restarts)
    }

    /// The last lines a process wrote (stdout and stderr).
    pub fn recent_lines(&self, name: &str) -> Vec<String> {
        self.slots
            .iter()
            .find(|s| s.spec.name == name)
            .map_or_else(Vec::new, |s| s.tail.lines())
    }

    /// Time to the next readiness deadline or restart, at most one second.
    fn next_timer(&self) -> Duration {
        let now = Instant::now();
        self.slots
            .iter()
            .filter_map(|s| match s.state {
                State::Starting { since, .. } => {
                    Some((since + s.spec.ready_timeout).saturating_duration_since(now))
                }
                State::Backoff { at } => Some(at.saturating_duration_since(now)),
                _ => None,
            })
            .min()
            .unwrap_or(Duration::from_secs(1))
            .min(Duration::from_secs(1))
    }

    fn fail(&mut self, failure: ProcessFailure) {
        if self.failure.is_none() {
            tracing::error!("{failure}");
            self.failure = Some(failure);
        }
    }

    /// Starts pending processes in order, restarts due ones, enforces readiness deadlines.
    fn advance(&mut self, out: &mut Vec<SupervisorEvent>) {
        if self.failure.is_some() {
            return;
        }
        let now = Instant::now();
        for i in 0..self.slots.len() {
            let state = self.slots[i].state;
            match state {
                State::Starting { pid, since }
                    if now - since > self.slots[i].spec.ready_timeout =>
                {
                    let slot = &self.slots[i];
                    let failure = ProcessFailure::NotReady {
                        process: slot.spec.name.clone(),
                        ready: slot.spec.ready.clone(),
                        timeout: slot.spec.ready_timeout,
                        last_lines: slot.tail.lines(),
                    };
                    // It hangs: no grace.
                    let _ = killpg(Pid::from_raw(pid as i32), Signal::SIGKILL);
                    self.fail(failure);
                    return;
                }
                State::Backoff { at } if now >= at && !self.start(i, out) => return,
                State::Pending => {
                    // Start order: every earlier process must be ready (or gone for good
                    // without failing the run).
                    let before_ready = self.slots[..i]
                        .iter()
                        .all(|s| matches!(s.state, State::Running { .. } | State::Exited(_)));
                    if !before_ready || !self.start(i, out) {
                        return;
                    }
                }
                _ => {}
            }
        }
    }

    /// Spawns slot `i`; false (and the run failed) when that is impossible.
    fn start(&mut self, i: usize, out: &mut Vec<SupervisorEvent>) -> bool {
        let slot = &mut self.slots[i];
        slot.generation += 1;
        slot.tail.clear();
        let spawned = child::spawn(SpawnRequest {
            slot: i,
            generation: slot.generation,
            name: &slot.spec.name,
            path: &slot.path,
            args: &slot.args,
            nice: if self.nice_applies { slot.spec.nice } else { 0 },
            ready: &slot.spec.ready,
            tail: slot.tail.clone(),
            events: self.events_tx.clone(),
        });
        match spawned {
            Ok(pid) => {
                tracing::info!(
                    "started {} (pid {pid}{})",
                    slot.spec.name,
                    if slot.restarts > 0 {
                        format!(", restart {}", slot.restarts)
                    } else {
                        String::new()
                    }
                );
                slot.state = State::Starting {
                    pid,
                    since: Instant::now(),
                };
                out.push(SupervisorEvent::Started {
                    process: slot.spec.name.clone(),
                    pid,
                    restart: slot.restarts,
                });
                true
            }
            Err(e) => {
                let failure = ProcessFailure::Spawn {
                    process: slot.spec.name.clone(),
                    path: slot.path.clone(),
                    reason: e.to_string(),
                };
                slot.state = State::Exited(ExitDescription::Code(-1));
                self.fail(failure);
                false
            }
        }
    }

    fn handle(&mut self, event: ChildEvent, out: &mut Vec<SupervisorEvent>) {
        match event {
            ChildEvent::Ready { slot, generation } => {
                let s = &mut self.slots[slot];
                if s.generation != generation {
                    return;
                }
                if let State::Starting { pid, since } = s.state {
                    s.state = State::Running {
                        pid,
                        since: Instant::now(),
                    };
                    tracing::info!("{} is ready after {:.2?}", s.spec.name, since.elapsed());
                    out.push(SupervisorEvent::Ready {
                        process: s.spec.name.clone(),
                        after: since.elapsed(),
                    });
                }
            }
            ChildEvent::Exited {
                slot,
                generation,
                status,
            } => {
                if status.by_signal() {
                    self.signal_deaths = true;
                }
                let s = &mut self.slots[slot];
                if s.generation != generation
                    || !matches!(s.state, State::Starting { .. } | State::Running { .. })
                {
                    return;
                }
                let failed = !status.success();
                if let (RestartPolicy::OnFailure { window, .. }, State::Running { since, .. }) =
                    (s.spec.restart, s.state)
                    && s.restarts > 0
                    && since.elapsed() >= window
                {
                    tracing::info!(
                        "{} had been ready for {:.0} s since its last restart: its restarts \
                         count afresh",
                        s.spec.name,
                        since.elapsed().as_secs_f64()
                    );
                    s.restarts = 0;
                }
                let next = match s.spec.restart {
                    RestartPolicy::OnFailure {
                        max_restarts,
                        backoff,
                        ..
                    } if failed && s.restarts < max_restarts && self.failure.is_none() => {
                        let after = backoff * 2u32.saturating_pow(s.restarts.min(16));
                        s.restarts += 1;
                        s.state = State::Backoff {
                            at: Instant::now() + after,
                        };
                        AfterExit::Restart {
                            attempt: s.restarts,
                            after,
                        }
                    }
                    _ => {
                        s.state = State::Exited(status);
                        if s.spec.fails_run {
                            AfterExit::RunFails
                        } else {
                            AfterExit::Gone
                        }
                    }
                };
                match next {
                    AfterExit::Restart { attempt, after } => tracing::warn!(
                        "{} died ({status}); restart {attempt} of {} in {after:.2?}",
                        s.spec.name,
                        match s.spec.restart {
                            RestartPolicy::OnFailure { max_restarts, .. } => max_restarts,
                            RestartPolicy::Never => 0,
                        }
                    ),
                    AfterExit::Gone => {
                        tracing::warn!("{} ended ({status}); the run goes on", s.spec.name)
                    }
                    AfterExit::RunFails => {}
                }
                out.push(SupervisorEvent::Exited {
                    process: s.spec.name.clone(),
                    status,
                    next,
                });
                if next == AfterExit::RunFails {
                    let failure = ProcessFailure::Died {
                        process: s.spec.name.clone(),
                        status,
                        restarts: s.restarts,
                        last_lines: s.tail.lines(),
                    };
                    self.fail(failure);
                }
            }
        }
    }

    /// Stops every process in reverse start order: SIGTERM to its group, SIGKILL after the
    /// graph's grace period. Then removes the stale iceoryx2 resources of dead nodes when some
    /// process ended by a signal (every orl process also does this at start-up).
    pub fn stop(&mut self) -> StopReport {
        let mut report = StopReport::default();
        if self.stopped {
            return report;
        }
        self.stopped = true;
        // Exits that happened meanwhile.
        while let Ok(event) = self.events_rx.try_recv() {
            self.record_exit(event);
        }
        for i in (0..self.slots.len()).rev() {
            let pid = match self.slots[i].state {
                State::Starting { pid, .. } | State::Running { pid, .. } => pid,
                _ => {
                    report.processes.push(StopOutcome {
                        process: self.slots[i].spec.name.clone(),
                        status: None,
                        killed: false,
                    });
                    continue;
                }
            };
            let group = Pid::from_raw(pid as i32);
            let _ = killpg(group, Signal::SIGTERM);
            let mut status = self.wait_exit(i, self.stop_grace);
            let killed = status.is_none();
            if killed {
                tracing::warn!(
                    "{} ignored SIGTERM for {:?}; sending SIGKILL",
                    self.slots[i].spec.name,
                    self.stop_grace
                );
                let _ = killpg(group, Signal::SIGKILL);
                status = self.wait_exit(i, Duration::from_secs(5));
            }
            // Whatever else is still in its group (a grandchild) goes too.
            let _ = killpg(group, Signal::SIGKILL);
            self.slots[i].state = State::Exited(status.unwrap_or(ExitDescription::Code(-1)));
            report.processes.push(StopOutcome {
                process: self.slots[i].spec.name.clone(),
                status,
                killed,
            });
        }
        if self.signal_deaths {
            report.cleaned_nodes = clean_dead_nodes();
        }
        report
    }

    fn record_exit(&mut self, event: ChildEvent) -> Option<(usize, ExitDescription)> {
        if let ChildEvent::Exited {
            slot,
            generation,
            status,
        } = event
        {
            if status.by_signal() {
                self.signal_deaths = true;
            }
            let s = &mut self.slots[slot];
            if s.generation == generation {
                s.state = State::Exited(status);
                return Some((slot, status));
            }
        }
        None
    }

    fn wait_exit(&mut self, slot: usize, timeout: Duration) -> Option<ExitDescription> {
        let deadline = Instant::now() + timeout;
        loop {
            if let State::Exited(status) = self.slots[slot].state {
                return Some(status);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events_rx.recv_timeout(left) {
                Ok(event) => {
                    if let Some((i, status)) = self.record_exit(event)
                        && i == slot
                    {
                        return Some(status);
                    }
                }
                Err(_) => return None,
            }
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Removes the stale resources of every dead iceoryx2 node; returns how many it removed.
fn clean_dead_nodes() -> usize {
    match orl_messages::ipc::cleanup_dead_nodes(iceoryx2::config::Config::global_config()) {
        Ok(report) => {
            for (node, reason) in &report.failed {
                tracing::warn!("could not clean up dead node {node:?}: {reason}");
            }
            report.removed.len()
        }
        Err(e) => {
            tracing::warn!("cleaning up dead nodes: {e}");
            0
        }
    }
}
