//! The 1 kHz control loop: it samples the prepared trajectories, sends one position command
//! per cycle through [`SafeArm`], mirrors every state and command, and brakes the arm to rest
//! when an input falls silent or a stop is requested.
//!
//! Everything the loop needs is allocated before it starts: trajectories arrive timed and
//! sampled ([`PreparedPlan`]), results leave through fixed-capacity lock-free rings
//! ([`rtrb`]), and the brake runs the allocation-free braking law. The loop never locks and
//! never prints; another thread drains the rings, publishes and logs. Only a driver error
//! allocates (its message), which ends the motion anyway.
//!
//! Pacing: while commanding, the driver's `send` clocks the loop (it returns with the state
//! of the next robot cycle, as libfranka's control callback is clocked by the robot, and as
//! orl-sim does in both modes); between motions the loop reads the state on absolute 1 ms
//! deadlines of CLOCK_MONOTONIC.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use orl_drivers::safety::envelope::JointEnvelope;
use orl_drivers::{ArmCommand, ArmDriver, ArmError, Grasp, GripperDriver, SafeArm, SafetyState};
use orl_messages::clock::monotonic_ns;
use orl_messages::{
    CommandMode, ExecEventKind, ExecFault, FixedString, GripperAction, GripperCommand,
    JointCommand, RobotState,
};
use orl_robot_model::limits::{DOF, JointLimits};

use crate::brake::{Brake, brake_envelopes};
use crate::plan::PreparedPlan;
use orl_messages::clock::sleep_until_ns;

/// Control period, ns.
pub const PERIOD_NS: u64 = 1_000_000;

/// Cycles a brake or a stop after an error may take before the loop gives up on the arm.
const MAX_BRAKE_CYCLES: usize = 3000;

/// Consecutive backend failures after which the arm is taken as lost.
const MAX_BACKEND_FAILURES: usize = 5;

/// `|d| > tolerance`, true for NaN.
pub(crate) fn beyond(d: f64, tolerance: f64) -> bool {
    d.is_nan() || d.abs() > tolerance
}

/// Short text carried by loop events (copied, never allocated, on the loop thread).
pub type Text = FixedString<96>;

/// `s`, cut at a character boundary to fit a [`Text`].
pub fn text(s: &str) -> Text {
    let mut end = s.len().min(Text::CAPACITY);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    Text::from_text(&s[..end]).unwrap_or_default()
}

/// Why the loop reports what it reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reason {
    None,
    /// SafeArm refused a command (and braked the arm itself).
    Refused(orl_drivers::Violation),
    /// The arm driver failed or its state fell silent.
    Backend(Text),
    /// The launcher's heartbeat is older than its deadline.
    HeartbeatSilent {
        age_ms: u64,
    },
    /// The hand failed.
    Gripper(Text),
    /// A grasp closed without holding anything inside its tolerance.
    GraspMissed {
        width: f64,
    },
    /// The arm is not where the plan starts (it moved since the plan was prepared).
    StartMismatch {
        joint: usize,
        measured: f64,
        expected: f64,
    },
    /// SIGINT/SIGTERM or [`Shared::stop`].
    Requested,
    /// The brake could not bring the arm to rest.
    NotAtRest,
}

impl Reason {
    /// Its class on the events the executive publishes.
    pub fn fault(&self) -> ExecFault {
        match self {
            Reason::None => ExecFault::None,
            Reason::Refused(_) => ExecFault::Refused,
            Reason::Backend(_) => ExecFault::Arm,
            Reason::HeartbeatSilent { .. } => ExecFault::Heartbeat,
            Reason::Gripper(_) => ExecFault::Gripper,
            Reason::GraspMissed { .. } => ExecFault::GraspMissed,
            Reason::StartMismatch { .. } => ExecFault::StartMismatch,
            Reason::Requested => ExecFault::Requested,
            Reason::NotAtRest => ExecFault::NotAtRest,
        }
    }
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Reason::None => Ok(()),
            Reason::Refused(v) => write!(f, "SafeArm refused a command: {v}"),
            Reason::Backend(t) => write!(f, "arm driver: {t}"),
            Reason::HeartbeatSilent { age_ms } => {
                write!(f, "launcher heartbeat silent for {age_ms} ms")
            }
            Reason::Gripper(t) => write!(f, "gripper: {t}"),
            Reason::GraspMissed { width } => {
                write!(f, "grasp held nothing (opening {width:.4} m)")
            }
            Reason::StartMismatch {
                joint,
                measured,
                expected,
            } => write!(
                f,
                "arm moved since the plan was prepared: joint {} at {measured:.4}, plan starts \
                 at {expected:.4}",
                joint + 1
            ),
            Reason::Requested => write!(f, "stop requested"),
            Reason::NotAtRest => write!(f, "the arm could not be brought to rest"),
        }
    }
}

/// One event of the loop, turned into a [`orl_messages::ExecEvent`] by the publishing thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopEvent {
    pub kind: ExecEventKind,
    /// [`PreparedPlan::sequence`] (0 between plans).
    pub plan: u64,
    /// Action index, `u32::MAX` when not about one action.
    pub action: u32,
    /// CLOCK_MONOTONIC, ns.
    pub time_ns: u64,
    pub reason: Reason,
}

/// One control cycle as it is mirrored: the state measured after it and the command sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    pub state: RobotState,
    pub command: Option<JointCommand>,
}

/// Flags shared with the other threads (atomics only).
#[derive(Debug, Default)]
pub struct Shared {
    /// Bring the arm to rest and leave the loop.
    pub stop: AtomicBool,
    /// CLOCK_MONOTONIC ns at which the newest launcher heartbeat was sent.
    pub heartbeat_ns: AtomicU64,
    /// True while a plan executes.
    pub busy: AtomicBool,
}

/// A hand command for the gripper thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperRequest {
    pub command: GripperCommand,
    /// Grasp tolerance on the opening, m, both ways.
    pub epsilon: f64,
}

/// What the gripper thread answers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GripperOutcome {
    Moved,
    Grasped { held: bool, width: f64 },
    Failed(Text),
}

/// The loop's end of the gripper thread.
#[derive(Debug)]
pub struct GripperLink {
    pub requests: rtrb::Producer<GripperRequest>,
    pub outcomes: rtrb::Consumer<GripperOutcome>,
}

/// The gripper thread's end.
#[derive(Debug)]
pub struct GripperServerPorts {
    pub requests: rtrb::Consumer<GripperRequest>,
    pub outcomes: rtrb::Producer<GripperOutcome>,
}

/// A connected pair of gripper ports.
pub fn gripper_link() -> (GripperLink, GripperServerPorts) {
    let (rq, rc) = rtrb::RingBuffer::new(4);
    let (oq, oc) = rtrb::RingBuffer::new(4);
    (
        GripperLink {
            requests: rq,
            outcomes: oc,
        },
        GripperServerPorts {
            requests: rc,
            outcomes: oq,
        },
    )
}

/// Runs hand requests on `gripper` until the loop drops its end.
pub fn serve_gripper<G: GripperDriver>(mut gripper: G, mut ports: GripperServerPorts) {
    loop {
        match ports.requests.pop() {
            Ok(request) => {
                let c = request.command;
                let outcome = match c.action {
                    GripperAction::Hold => Ok(GripperOutcome::Moved),
                    GripperAction::Move => gripper
                        .move_to(c.width, c.speed)
                        .map(|()| GripperOutcome::Moved),
                    GripperAction::Grasp => gripper
                        .grasp(&Grasp {
                            width: c.width,
                            speed: c.speed,
                            force: c.force,
                            epsilon_inner: request.epsilon,
                            epsilon_outer: request.epsilon,
                        })
                        .map(|held| GripperOutcome::Grasped {
                            held,
                            width: gripper.read_state().map(|s| s.width).unwrap_or(f64::NAN),
                        }),
                };
                let outcome =
                    outcome.unwrap_or_else(|e| GripperOutcome::Failed(text(&e.to_string())));
                if ports.outcomes.push(outcome).is_err() {
                    tracing::error!("gripper outcome ring full; outcome dropped");
                }
            }
            Err(_) if ports.requests.is_abandoned() => return,
            Err(_) => std::thread::sleep(Duration::from_millis(1)),
        }
    }
}

/// Everything the loop talks through.
#[derive(Debug)]
pub struct LoopPorts {
    /// Prepared plans in.
    pub plans: rtrb::Consumer<Box<PreparedPlan>>,
    /// Plans handed back once run, so that they are freed off the loop thread.
    pub spent: rtrb::Producer<Box<PreparedPlan>>,
    pub events: rtrb::Producer<LoopEvent>,
    pub records: rtrb::Producer<CycleRecord>,
    pub gripper: Option<GripperLink>,
    pub shared: Arc<Shared>,
}

/// The other ends of [`LoopPorts`].
#[derive(Debug)]
pub struct LoopPeer {
    pub plans: rtrb::Producer<Box<PreparedPlan>>,
    pub spent: rtrb::Consumer<Box<PreparedPlan>>,
    pub events: rtrb::Consumer<LoopEvent>,
    pub records: rtrb::Consumer<CycleRecord>,
    pub shared: Arc<Shared>,
}

/// Ring sizes: a second of records and a few hundred events outlast any stall of the
/// publishing thread that matters.
pub const RECORD_RING: usize = 1024;
pub const EVENT_RING: usize = 256;

/// Connected loop ports; `gripper` is the loop's end of [`gripper_link`], if there is a hand.
pub fn loop_ports(gripper: Option<GripperLink>) -> (LoopPorts, LoopPeer) {
    let shared = Arc::new(Shared::default());
    shared.heartbeat_ns.store(monotonic_ns(), Ordering::Relaxed);
    let (pp, pc) = rtrb::RingBuffer::new(2);
    let (sp, sc) = rtrb::RingBuffer::new(4);
    let (ep, ec) = rtrb::RingBuffer::new(EVENT_RING);
    let (rp, rc) = rtrb::RingBuffer::new(RECORD_RING);
    (
        LoopPorts {
            plans: pc,
            spent: sp,
            events: ep,
            records: rp,
            gripper,
            shared: Arc::clone(&shared),
        },
        LoopPeer {
            plans: pp,
            spent: sc,
            events: ec,
            records: rc,
            shared,
        },
    )
}

/// Limits and deadlines of the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopConfig {
    pub limits: JointLimits,
    /// The scale the trajectories were planned with; the brake uses it too.
    pub speed_scale: f64,
    /// Enforce the launcher heartbeat with this deadline.
    pub heartbeat_deadline: Option<Duration>,
    /// Largest distance (rad, any joint) between the measured position and a plan's start.
    pub start_tolerance: f64,
    /// Compute time per cycle counted as over budget (REFERENCE: about 500 us is the user's).
    pub budget: Duration,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            limits: JointLimits::panda(),
            speed_scale: 0.5,
            heartbeat_deadline: None,
            start_tolerance: 0.01,
            budget: Duration::from_micros(500),
        }
    }
}

/// Counts per microsecond up to 20 ms (fixed storage: recording never allocates).
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Box<[u32]>,
    count: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            bins: vec![0; 20_000].into_boxed_slice(),
            count: 0,
            max_ns: 0,
        }
    }
}

impl Histogram {
    pub fn record(&mut self, ns: u64) {
        let bin = ((ns / 1000) as usize).min(self.bins.len() - 1);
        self.bins[bin] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The upper edge (us) of the bin holding quantile `p` in [0, 1].
    pub fn quantile_us(&self, p: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((p * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n as u64;
            if seen >= rank {
                return Some(i as u64 + 1);
            }
        }
        None
    }
}

/// Timing of the commanding cycles.
#[derive(Debug, Clone, Default)]
pub struct CycleStats {
    /// Loop work per cycle: from the return of one `send` to the call of the next.
    pub compute: Histogram,
    /// Time between the returns of consecutive `send`s.
    pub period: Histogram,
    /// Cycles whose compute exceeded [`LoopConfig::budget`].
    pub over_budget: u64,
    /// Cycles whose period exceeded 1.5 ms (the robot would have missed a command).
    pub late: u64,
}

/// How a plan ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    Finished,
    /// Refused or failed; the arm was brought to rest.
    Failed(Reason),
    /// Stopped by the watchdog or on request; the arm was brought to rest.
    Stopped(Reason),
    /// A grasp held nothing ([`Reason::GraspMissed`]); the hand reopened and the arm backed
    /// out along the approach, to rest where it began.
    BackedOut(Reason),
}

/// The control loop over one arm.
pub struct ControlLoop<A: ArmDriver> {
    arm: SafeArm<A>,
    ports: LoopPorts,
    config: LoopConfig,
    brake_envelopes: [JointEnvelope; DOF],
    command_sequence: u64,
    /// Newest state mirrored.
    state: RobotState,
    stats: CycleStats,
    last_send_return_ns: Option<u64>,
    idle_deadline_ns: u64,
    /// The silence last reported while idle (reported once per episode).
    idle_silence: Option<Reason>,
    /// Gripper outcomes still to come for requests abandoned by a stop.
    gripper_outstanding: usize,
    dropped_events: u64,
    dropped_records: u64,
}

impl<A: ArmDriver> ControlLoop<A> {
    /// Wraps `arm` in a [`SafeArm`] with `config.limits`.
    pub fn new(arm: A, config: LoopConfig, ports: LoopPorts) -> Self {
        let brake_envelopes = brake_envelopes(&config.limits, config.speed_scale);
        Self {
            arm: SafeArm::new(arm, &config.limits),
            ports,
            config,
            brake_envelopes,
            command_sequence: 0,
            state: RobotState::default(),
            stats: CycleStats::default(),
            last_send_return_ns: None,
            idle_deadline_ns: monotonic_ns(),
            idle_silence: None,
            gripper_outstanding: 0,
            dropped_events: 0,
            dropped_records: 0,
        }
    }

    pub fn arm(&self) -> &SafeArm<A> {
        &self.arm
    }

    pub fn arm_mut(&mut self) -> &mut SafeArm<A> {
        &mut self.arm
    }

    /// The flags shared with the other threads.
    pub fn shared(&self) -> &Arc<Shared> {
        &self.ports.shared
    }

    pub fn stats(&self) -> &CycleStats {
        &self.stats
    }

    /// Clears the timing statistics.
    pub fn reset_stats(&mut self) {
        self.stats = CycleStats::default();
        self.last_send_return_ns = None;
    }

    /// Events and records the rings could not take (their consumer fell behind).
    pub fn dropped(&self) -> (u64, u64) {
        (self.dropped_events, self.dropped_records)
    }

    /// The newest state read.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// Runs until [`Shared::stop`]: mirrors the state every millisecond, executes each plan
    /// that arrives; returns once the arm is at rest.
    pub fn run(&mut self) {
        while !self.ports.shared.stop.load(Ordering::Relaxed) {
            if let Ok(plan) = self.ports.plans.pop() {
                self.ports.shared.busy.store(true, Ordering::Release);
                self.execute(&plan);
                self.end_motion(plan.sequence);
                self.ports.shared.busy.store(false, Ordering::Release);
                if let Err(rtrb::PushError::Full(plan)) = self.ports.spent.push(plan) {
                    // The peer never drains `spent`; freeing here is the lesser evil.
                    drop(plan);
                }
                continue;
            }
            self.idle_cycle();
        }
    }

    /// Ends the backend's motion once a plan is over (the arm is at rest): the Franka's
    /// control thread answers every robot cycle with a command while a motion runs, and
    /// would brake and fault after 20 cycles of the idle loop's silence. A failure to come
    /// to rest is reported as the plan's.
    fn end_motion(&mut self, plan: u64) {
        if let Err(e) = self.arm.stop() {
            let r = Self::reason_of(&e);
            self.emit(ExecEventKind::Failed, plan, u32::MAX, r);
        }
        self.last_send_return_ns = None;
    }

    fn emit(&mut self, kind: ExecEventKind, plan: u64, action: u32, reason: Reason) {
        let event = LoopEvent {
            kind,
            plan,
            action,
            time_ns: monotonic_ns(),
            reason,
        };
        if self.ports.events.push(event).is_err() {
            self.dropped_events += 1;
        }
    }

    /// Reads the state and mirrors it with the command sent (every cycle, also between
    /// motions, so that late subscribers and monitors see the arm).
    fn mirror(&mut self, command: Option<JointCommand>) -> Result<(), Reason> {
        let state = self
            .arm
            .read_state()
            .map_err(|e| Reason::Backend(text(&e.to_string())))?;
        self.state = state;
        if self
            .ports
            .records
            .push(CycleRecord { state, command })
            .is_err()
        {
            self.dropped_records += 1;
        }
        Ok(())
    }

    /// The input that fell silent, or a requested stop.
    fn silence(&self) -> Option<Reason> {
        if self.ports.shared.stop.load(Ordering::Relaxed) {
            return Some(Reason::Requested);
        }
        if let Some(deadline) = self.config.heartbeat_deadline {
            let beat = self.ports.shared.heartbeat_ns.load(Ordering::Relaxed);
            let age = monotonic_ns().saturating_sub(beat);
            if age > deadline.as_nanos() as u64 {
                return Some(Reason::HeartbeatSilent {
                    age_ms: age / 1_000_000,
                });
            }
        }
        None
    }

    /// One cycle between motions: mirror, watch, sleep to the next absolute deadline.
    fn idle_cycle(&mut self) {
        let silence = match self.mirror(None) {
            Err(r) => Some(r),
            Ok(()) => match self.silence() {
                Some(Reason::Requested) | None => None,
                other => other,
            },
        };
        match (silence, self.idle_silence) {
            (Some(r), None) => {
                self.emit(ExecEventKind::Watchdog, 0, u32::MAX, r);
                self.idle_silence = Some(r);
            }
            (None, Some(_)) => self.idle_silence = None,
            _ => {}
        }
        self.sleep_period();
    }

    fn sleep_period(&mut self) {
        let now = monotonic_ns();
        self.idle_deadline_ns += PERIOD_NS;
        if self.idle_deadline_ns < now {
            // Behind (after a motion or a stall): restart the grid from now.
            self.idle_deadline_ns = now + PERIOD_NS;
        }
        sleep_until_ns(self.idle_deadline_ns);
    }

    /// Sends one position command and mirrors the cycle.
    fn command(&mut self, q: [f64; DOF]) -> Result<(), ArmError> {
        let before = monotonic_ns();
        if let Some(last) = self.last_send_return_ns {
            let compute = before - last;
            self.stats.compute.record(compute);
            if compute > self.config.budget.as_nanos() as u64 {
                self.stats.over_budget += 1;
            }
        }
        let command = ArmCommand::Position(q);
        let sent = self.arm.send(&command);
        let after = monotonic_ns();
        if let Some(last) = self.last_send_return_ns {
            let period = after - last;
            self.stats.period.record(period);
            if period > PERIOD_NS * 3 / 2 {
                self.stats.late += 1;
            }
        }
        self.last_send_return_ns = Some(after);
        sent?;
        self.command_sequence += 1;
        let record = JointCommand {
            time_ns: before,
            sequence: self.command_sequence,
            mode: CommandMode::Position,
            values: q,
            gripper: GripperCommand::default(),
        };
        self.mirror(Some(record)).map_err(|r| ArmError::Backend {
            reason: r.to_string(),
            log: Default::default(),
        })
    }

    /// Brakes the commanded motion to rest within the limits.
    fn brake(&mut self) -> Result<(), Reason> {
        if self.arm.state() != SafetyState::Active {
            return self.settle();
        }
        let Some(motion) = self.arm.commanded().copied() else {
            return Ok(()); // nothing commanded since the start: at rest
        };
        let mut brake = Brake::new(&motion, &self.brake_envelopes);
        let mut cycles = 0;
        while !brake.is_at_rest() {
            if cycles == MAX_BRAKE_CYCLES {
                return Err(Reason::NotAtRest);
            }
            let q = brake.step();
            if self.command(q).is_err() {
                // SafeArm refused the brake's step or the backend failed: SafeArm's own
                // stopping law takes over.
                return self.settle();
            }
            cycles += 1;
        }
        self.last_send_return_ns = None;
        Ok(())
    }

    /// After an error: lets SafeArm's stopping law run to rest.
    fn settle(&mut self) -> Result<(), Reason> {
        let mut failures = 0;
        for _ in 0..MAX_BRAKE_CYCLES {
            if matches!(self.arm.state(), SafetyState::AtRest(_)) {
                self.last_send_return_ns = None;
                return Ok(());
            }
            if self.arm.state() == SafetyState::Active {
                // Active after an error means the backend failed outside a send: brake.
                return self.brake();
            }
            // The command is ignored while stopping; SafeArm sends its stopping step.
            let hold = self.state.q;
            match self.arm.send(&ArmCommand::Position(hold)) {
                Err(ArmError::Backend { .. }) => {
                    failures += 1;
                    if failures >= MAX_BACKEND_FAILURES {
                        return Err(Reason::NotAtRest);
                    }
                }
                _ => failures = 0,
            }
            let _ = self.mirror(None);
        }
        Err(Reason::NotAtRest)
    }

    /// Stops after `reason`, reports it, returns the outcome.
    fn stop_with(&mut self, plan: u64, action: u32, reason: Reason) -> Outcome {
        let watchdog = matches!(reason, Reason::HeartbeatSilent { .. } | Reason::Backend(_));
        if watchdog {
            self.emit(ExecEventKind::Watchdog, plan, action, reason);
            // Reported now; the idle loop reports it again only after it recovered.
            self.idle_silence = Some(reason);
        } else if !matches!(reason, Reason::Requested) {
            self.emit(ExecEventKind::Failed, plan, action, reason);
        }
        match self.brake() {
            Ok(()) => {
                self.emit(ExecEventKind::Stopped, plan, action, reason);
                if watchdog || matches!(reason, Reason::Requested) {
                    Outcome::Stopped(reason)
                } else {
                    Outcome::Failed(reason)
                }
            }
            Err(r) => {
                self.emit(ExecEventKind::Failed, plan, action, r);
                Outcome::Failed(r)
            }
        }
    }

    fn reason_of(e: &ArmError) -> Reason {
        match e {
            ArmError::Refused { violation, .. } => Reason::Refused(*violation),
            other => Reason::Backend(text(&other.to_string())),
        }
    }

    /// Runs `plan` to its end, or brakes to rest on the first problem; reports every step as
    /// [`LoopEvent`]s.
    pub fn execute(&mut self, plan: &PreparedPlan) -> Outcome {
        let seq = plan.sequence;
        self.last_send_return_ns = None;
        // A stop before this plan left SafeArm at rest: start a new motion.
        if self.arm.reset().is_err() {
            let _ = self.settle();
            let _ = self.arm.reset();
        }
        let start_ok = self.mirror(None).and_then(|()| match self.silence() {
            Some(r) => Err(r),
            None => Ok(()),
        });
        if let Err(r) = start_ok {
            self.emit(ExecEventKind::Failed, seq, u32::MAX, r);
            return Outcome::Failed(r);
        }
        if let Some(start) = plan.start() {
            let q = self.state.q;
            if let Some(joint) =
                (0..DOF).find(|&j| beyond(q[j] - start[j], self.config.start_tolerance))
            {
                let r = Reason::StartMismatch {
                    joint,
                    measured: q[joint],
                    expected: start[joint],
                };
                self.emit(ExecEventKind::Failed, seq, u32::MAX, r);
                return Outcome::Failed(r);
            }
        }
        self.emit(ExecEventKind::Started, seq, u32::MAX, Reason::None);
        for (index, action) in plan.actions.iter().enumerate() {
            let index32 = index as u32;
            self.emit(ExecEventKind::ActionStarted, seq, index32, Reason::None);
            if let Err(stopped) = self.follow(seq, index32, &action.trajectory) {
                return stopped;
            }
            if action.gripper.action != GripperAction::Hold
                && let Err(r) = self.run_gripper(action.gripper, plan.grasp_epsilon)
            {
                return match (&action.back_out, r) {
                    (Some((open, path)), Reason::GraspMissed { .. }) => {
                        self.back_out(seq, index32, r, *open, path, plan.grasp_epsilon)
                    }
                    _ => self.stop_with(seq, index32, r),
                };
            }
            self.emit(ExecEventKind::ActionDone, seq, index32, Reason::None);
        }
        self.emit(ExecEventKind::Finished, seq, u32::MAX, Reason::None);
        Outcome::Finished
    }

    /// Sends `trajectory`'s samples, one a cycle, watching the inputs; on the first problem
    /// the arm is stopped and the outcome returned as the error.
    fn follow(
        &mut self,
        seq: u64,
        action: u32,
        trajectory: &crate::trajectory::JointTrajectory,
    ) -> Result<(), Outcome> {
        for q in &trajectory.samples {
            if let Some(r) = self.silence() {
                return Err(self.stop_with(seq, action, r));
            }
            if let Err(e) = self.command(*q) {
                let r = Self::reason_of(&e);
                drop(e);
                return Err(self.stop_with(seq, action, r));
            }
        }
        self.last_send_return_ns = None;
        Ok(())
    }

    /// After the missed grasp `missed` at the end of action `action`: opens the hand with
    /// `open` and runs `path` (the approach reversed), so the fingers leave the object's
    /// surroundings the way they came. Any problem on the way stops the arm as usual.
    fn back_out(
        &mut self,
        seq: u64,
        action: u32,
        missed: Reason,
        open: GripperCommand,
        path: &crate::trajectory::JointTrajectory,
        epsilon: f64,
    ) -> Outcome {
        if let Err(r) = self.run_gripper(open, epsilon) {
            return self.stop_with(seq, action, r);
        }
        if let Err(stopped) = self.follow(seq, action, path) {
            return stopped;
        }
        self.emit(ExecEventKind::BackedOut, seq, action, missed);
        Outcome::BackedOut(missed)
    }

    /// Runs a hand command with the arm at rest, holding it where it was commanded (a
    /// Franka's motion needs a command every cycle; the hand is a driver of its own),
    /// mirroring and watching meanwhile.
    fn run_gripper(&mut self, command: GripperCommand, epsilon: f64) -> Result<(), Reason> {
        let Some(link) = self.ports.gripper.as_mut() else {
            return Err(Reason::Gripper(text("no gripper driver in this executive")));
        };
        // Outcomes of requests abandoned by an earlier stop arrive first.
        while self.gripper_outstanding > 0 {
            if link.outcomes.pop().is_ok() {
                self.gripper_outstanding -= 1;
            } else {
                std::thread::sleep(Duration::from_millis(1));
                if self.ports.shared.stop.load(Ordering::Relaxed) {
                    return Err(Reason::Requested);
                }
            }
        }
        if link
            .requests
            .push(GripperRequest { command, epsilon })
            .is_err()
        {
            return Err(Reason::Gripper(text("gripper request ring full")));
        }
        self.gripper_outstanding = 1;
        loop {
            let polled = self.ports.gripper.as_mut().map(|l| l.outcomes.pop());
            if let Some(Ok(outcome)) = polled {
                self.gripper_outstanding = 0;
                return match outcome {
                    GripperOutcome::Moved => Ok(()),
                    GripperOutcome::Grasped { held: true, .. } => Ok(()),
                    GripperOutcome::Grasped { held: false, width } => {
                        Err(Reason::GraspMissed { width })
                    }
                    GripperOutcome::Failed(t) => Err(Reason::Gripper(t)),
                };
            }
            if let Some(r) = self.silence() {
                return Err(r);
            }
            let hold = self
                .arm
                .commanded()
                .filter(|_| self.arm.state() == SafetyState::Active)
                .map(|m| std::array::from_fn(|j| m[j].q));
            match hold {
                // Each command waits for the arm's next cycle: that paces the wait.
                Some(q) => self.command(q).map_err(|e| Self::reason_of(&e))?,
                None => {
                    self.mirror(None)?;
                    self.sleep_period();
                }
            }
        }
    }

    /// Brings the arm to rest and stops the backend (on shutdown).
    pub fn shutdown(&mut self) -> Result<(), ArmError> {
        let _ = self.brake();
        self.arm.stop()
    }
}
