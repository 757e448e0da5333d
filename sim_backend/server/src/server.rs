//! [`SimServer`]: the world, its ports and the 1 kHz loop (paced or lock-step).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nalgebra::Isometry3;
use orl_drivers::sim_client::protocol::{
    ArmReflex, Displacement, ReflexLimit, SIM_JOINT_COMMAND, SIM_REQUEST, SIM_ROBOT_STATE,
    SIM_STATUS, STATUS_PERIOD_STEPS, SimRequest, SimRequestKind, SimStatus,
};
use orl_messages::clock::monotonic_ns;
use orl_messages::{
    FixedString, GripperAction, Ipc, JointCommand, RobotState, TopicPublisher, TopicSubscriber,
};
use orl_scenario::Scenario;
use orl_sim_world::{
    ArmCommand, ArmFault, GripperCommand, LimitKind, SimConfig, SimError, SimWorld,
};

use crate::cycle_timing::PeriodHistogram;
use crate::depth_stream::{DepthStream, RenderJob};
use crate::error::ServerError;
use crate::gripper_task::GripperTask;
use crate::robot_state::{arm_command, fill_robot_state, gripper_command, pose_message};
use orl_messages::clock::sleep_until_ns;
use orl_process::scheduling::{LOOP_PRIORITY, set_fifo};

/// The control period, ns.
const PERIOD_NS: u64 = 1_000_000;

/// Real time: default ticks a commanded motion waits for a late command before the world
/// steps without one (which holds the arm, braking it as a robot that lost its controller; at
/// speed that trips the reflex). Five ticks: the deadline of `orl/sim/joint_command`. The wait
/// keeps a client on a non-real-time host from tripping the reflex by a few late samples.
pub const LATE_COMMAND_TICKS: u32 = 5;

/// Real time: SCHED_FIFO priority of the physics thread, the executive's control thread's: the
/// two 1 kHz loops of the simulated cell (each sleeps most of its period).
const SIM_PRIORITY: i32 = LOOP_PRIORITY;

/// Real time: most ticks stepped after a stop request to let a still-moving arm come to rest.
const SETTLE_TICKS: u32 = 2000;

/// Lock-step: an idle server repeats the state of its current step (same sequence) this
/// often, so that a client connecting late receives it (iceoryx2 hands a late subscriber the
/// history only when the publisher next sends) and can tell an idle server from a dead one.
/// Inside the 5 ms deadline of `orl/sim/robot_state`.
const LOCKSTEP_HEARTBEAT: Duration = Duration::from_millis(2);

/// Lock-step: how long the loop sleeps on the command listener before looking at requests
/// and the stop flag again.
const IDLE_POLL: Duration = Duration::from_millis(1);

/// Lock-step: the longest a gripper request may run, steps (10 s of simulated time).
const MAX_GRIPPER_STEPS: u64 = 10_000;

/// Everything `orl-sim` is started with.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    pub scenario: PathBuf,
    /// Draw the scene from this seed; `None` for the scenario's nominal scene.
    pub seed: Option<u64>,
    /// iceoryx2 service prefix (empty: none).
    pub namespace: String,
    /// One step per received command instead of a paced 1 kHz clock.
    pub lockstep: bool,
    /// Depth frames per second (simulated seconds in lock-step); 0 turns the camera off.
    pub depth_rate_hz: f64,
    /// Real time: ticks a commanded motion waits for a late command (see
    /// [`LATE_COMMAND_TICKS`]).
    pub late_command_ticks: u32,
    /// Ray-casting threads of the depth camera.
    pub render_threads: usize,
    /// Real time: ask for SCHED_FIFO on the physics thread (a refusal is logged and the loop
    /// runs at normal priority, the renderer below it).
    pub realtime_priority: bool,
    /// Fault injection for recovery tests: the first this many grasps find their object
    /// knocked out from between the fingers as they start to close ([`knock_target`]).
    pub knock_grasps: u32,
    /// The camera's true mount: the scenario's displaced by this (sim-only truth; what the
    /// stack believes stays the scenario's or its hand-eye file's).
    pub camera_mount_offset: Option<orl_sim_world::MountOffset>,
    /// Real time: the arm follows the stack's measured robot state (`orl/robot_state`) instead
    /// of taking joint commands: another arm (franka-sim, a Franka) is commanded, and this
    /// world simulates its hand, its objects and its camera around it.
    pub follow_arm: bool,
}

/// Every core but one, which the physics thread keeps (at least one).
pub fn default_render_threads() -> usize {
    std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .saturating_sub(1)
        .max(1)
}

impl ServerConfig {
    pub fn new(scenario: impl Into<PathBuf>) -> Self {
        Self {
            scenario: scenario.into(),
            seed: None,
            namespace: String::new(),
            lockstep: false,
            depth_rate_hz: 30.0,
            late_command_ticks: LATE_COMMAND_TICKS,
            render_threads: default_render_threads(),
            realtime_priority: true,
            knock_grasps: 0,
            camera_mount_offset: None,
            follow_arm: false,
        }
    }
}

/// Objects farther than this from the TCP (horizontally) are not between the fingers, m.
const KNOCK_REACH: f64 = 0.1;
/// How far beyond its footprint a knocked object leaves the fingers' line, m (a finger pad
/// is 2 cm wide).
const KNOCK_CLEARANCE: f64 = 0.03;

/// Where a knock puts the object nearest between the fingers of a hand at `tcp`: moved
/// horizontally across the fingers' closing axis (along the hand's x) by its footprint radius
/// plus [`KNOCK_CLEARANCE`], to the side nearer its table's centre, so that the fingers close
/// on nothing and the object still stands on its table. `None` when no object is near.
pub fn knock_target(world: &SimWorld) -> Option<(String, Isometry3<f64>)> {
    let tcp = world.tcp_pose();
    let at = tcp.translation.vector.xy();
    let held = world.held_body();
    let scene = world.scene();
    let (object, pose) = scene
        .objects
        .iter()
        .filter(|o| Some(o.name.as_str()) != held)
        .filter_map(|o| Some((o, world.body_pose(&o.name).ok()?)))
        .map(|(o, p)| ((p.translation.vector.xy() - at).norm(), o, p))
        .filter(|(d, _, _)| *d <= KNOCK_REACH)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, o, p)| (o, p))?;
    let across = (tcp.rotation * nalgebra::Vector3::x()).xy();
    let across = across.try_normalize(1e-6)?;
    let shift = across * (object.shape.footprint_radius() + KNOCK_CLEARANCE);
    let centre = scene
        .table(&object.support)
        .map_or(at, |t| t.pose.translation.vector.xy());
    let here = pose.translation.vector.xy();
    let to = [here + shift, here - shift]
        .into_iter()
        .min_by(|a, b| (a - centre).norm().total_cmp(&(b - centre).norm()))?;
    let mut moved = pose;
    moved.translation.vector.x = to.x;
    moved.translation.vector.y = to.y;
    Some((object.name.clone(), moved))
}

/// What a run did, logged at shutdown.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub steps: u64,
    pub commands: u64,
    /// Commands refused: while the reflex was active, or not finite.
    pub refused_commands: u64,
    pub reflexes: u64,
    /// Real time: ticks a commanded motion waited for a late command.
    pub late_command_ticks: u64,
    /// [`ServerConfig::follow_arm`]: measured states of the followed arm taken.
    pub followed_states: u64,
    /// Real time: ticks that went by entirely because the loop ran late (not caught up in a
    /// burst: a real arm does not step faster to make up for lost time).
    pub overruns: u64,
    pub frames_published: u64,
    pub frames_dropped: u64,
    /// Real time: wake-to-wake periods of the loop.
    pub periods: PeriodHistogram,
}

/// The served simulation.
pub struct SimServer {
    config: ServerConfig,
    world: SimWorld,
    states: TopicPublisher<RobotState>,
    status_out: TopicPublisher<SimStatus>,
    commands: TopicSubscriber<JointCommand>,
    requests: TopicSubscriber<SimRequest>,
    /// [`ServerConfig::follow_arm`]: the stack's measured states of the arm followed.
    followed: Option<TopicSubscriber<RobotState>>,
    depth: Option<DepthStream>,
    /// Steps between two depth frames; 0 without a camera.
    depth_period_steps: u64,
    frame_seed: u64,
    frames: u64,
    gripper: GripperTask,
    /// The last gripper sub-command of a JointCommand, so a repeated one is not restarted.
    last_sub_command: orl_messages::GripperCommand,
    /// The last accepted arm command while a motion is commanded.
    last_arm: Option<ArmCommand>,
    /// Grasps still to be knocked ([`ServerConfig::knock_grasps`]).
    knocks_left: u32,
    late_ticks: u32,
    /// A refused command has been logged since the last accepted one.
    refusal_logged: bool,
    status: SimStatus,
    status_dirty: bool,
    summary: RunSummary,
    /// Dropped last, after its ports.
    _ipc: Ipc,
}

fn reflex_message(fault: Option<&ArmFault>) -> ArmReflex {
    match fault {
        None => ArmReflex::default(),
        Some(f) => ArmReflex {
            active: true,
            joint: f.joint as u32,
            limit_kind: match f.kind {
                LimitKind::Position => ReflexLimit::Position,
                LimitKind::Velocity => ReflexLimit::Velocity,
                LimitKind::Acceleration => ReflexLimit::Acceleration,
                LimitKind::Jerk => ReflexLimit::Jerk,
            },
            value: f.value,
            limit: f.limit,
            step: f.step,
        },
    }
}

/// The text of a refusal, cut to what the status carries.
fn refusal(text: &str) -> FixedString<128> {
    let mut end = text.len().min(128);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    FixedString::from_text(&text[..end]).unwrap_or_default()
}

impl SimServer {
    /// The scene as simulated (ground truth: for the run's log and reports).
    pub fn scene(&self) -> &orl_scenario::SceneInstance {
        self.world.scene()
    }

    /// Where each object of the scene is now, `[x, y, z, yaw]` (ground truth: for the run's
    /// log and reports, never for the stack).
    pub fn object_poses(&self) -> Vec<(String, [f64; 4])> {
        self.world
            .scene()
            .objects
            .iter()
            .filter_map(|o| {
                let p = self.world.body_pose(&o.name).ok()?;
                let t = p.translation.vector;
                Some((o.name.clone(), [t.x, t.y, t.z, p.rotation.euler_angles().2]))
            })
            .collect()
    }

    /// Loads the scenario, builds the world and opens every port (and the render thread).
    pub fn new(config: ServerConfig) -> Result<Self, ServerError> {
        let rate = config.depth_rate_hz;
        if !(rate.is_finite() && (0.0..=1000.0).contains(&rate)) {
            return Err(ServerError::DepthRate(rate));
        }
        let path = config.scenario.clone();
        let scenario = Scenario::load(&path).map_err(|source| ServerError::Scenario {
            path: path.clone(),
            source,
        })?;
        let scene = match config.seed {
            Some(seed) => scenario
                .instantiate(seed)
                .map_err(|source| ServerError::Scenario {
                    path: path.clone(),
                    source,
                })?,
            None => scenario.nominal(),
        };
        let mut world = SimWorld::new(&scene, SimConfig::default())
            .map_err(|source| ServerError::World { path, source })?;
        if let Some(offset) = &config.camera_mount_offset {
            world.set_camera_mount(offset.apply(&scene.camera.mount.isometry()));
            tracing::info!(
                "camera mounted off the scenario's mount by {:?} m, {:?} rad (sim truth)",
                offset.translation,
                offset.rpy
            );
        }
        let ipc = Ipc::builder("orl-sim")
            .namespace(&config.namespace)
            .open()?;
        let report = ipc.cleanup_report();
        if !report.removed.is_empty() {
            tracing::info!(
                "removed the stale resources of {} dead node(s)",
                report.removed.len()
            );
        }
        for (node, reason) in &report.failed {
            tracing::warn!("could not clean up dead node {node:?}: {reason}");
        }
        let states = ipc.publisher(&SIM_ROBOT_STATE)?;
        let status_out = ipc.publisher(&SIM_STATUS)?;
        let commands = ipc.subscriber(&SIM_JOINT_COMMAND)?;
        let requests = ipc.subscriber(&SIM_REQUEST)?;
        if config.follow_arm && config.lockstep {
            return Err(ServerError::FollowInLockstep);
        }
        let followed = match config.follow_arm {
            true => Some(ipc.subscriber(&orl_messages::services::ROBOT_STATE)?),
            false => None,
        };
        let (depth, depth_period_steps) = if rate > 0.0 {
            // The physics thread runs SCHED_FIFO only in real time, when asked and allowed.
            let physics_fifo = !config.lockstep
                && config.realtime_priority
                && orl_process::scheduling::fifo_permitted();
            let stream = DepthStream::spawn(
                &config.namespace,
                *world.depth_camera(),
                config.lockstep,
                config.render_threads,
                !physics_fifo,
            )?;
            (Some(stream), ((1000.0 / rate).round() as u64).max(1))
        } else {
            (None, 0)
        };
        let status = SimStatus {
            lockstep: config.lockstep,
            ..SimStatus::default()
        };
        Ok(Self {
            frame_seed: config.seed.unwrap_or(0),
            knocks_left: config.knock_grasps,
            config,
            world,
            states,
            status_out,
            commands,
            requests,
            followed,
            depth,
            depth_period_steps,
            frames: 0,
            gripper: GripperTask::default(),
            last_sub_command: orl_messages::GripperCommand::default(),
            last_arm: None,
            late_ticks: 0,
            refusal_logged: false,
            status,
            status_dirty: true,
            summary: RunSummary::default(),
            _ipc: ipc,
        })
    }

    pub fn world(&self) -> &SimWorld {
        &self.world
    }

    pub fn config(&self) -> &ServerConfig {
        &self.config
    }

    fn now_ns(&self) -> u64 {
        if self.config.lockstep {
            self.world.step_count() * PERIOD_NS
        } else {
            monotonic_ns()
        }
    }

    /// Publishes the status and the state of the current step.
    fn publish_status_and_state(&mut self, time_ns: u64) -> Result<(), ServerError> {
        let step = self.world.step_count();
        self.status.time_ns = time_ns;
        self.status.step = step;
        self.status.reflex = reflex_message(self.world.arm().fault.as_ref());
        self.status.gripper = self.gripper.status(&self.world);
        self.status.ticks_lost = self.summary.overruns;
        self.status.longest_period_us = self.summary.periods.max_ns() / 1000;
        self.status_out.send_copy(self.status)?;
        self.status_dirty = false;
        let world = &self.world;
        self.states
            .publish_with(|s| fill_robot_state(world, s, time_ns, step))?;
        Ok(())
    }

    /// Publishes the status (if due), the state and (if due) a render job of the current step.
    fn publish_step(&mut self) -> Result<(), ServerError> {
        let time_ns = self.now_ns();
        let step = self.world.step_count();
        if self.status_dirty || step.is_multiple_of(STATUS_PERIOD_STEPS) {
            self.publish_status_and_state(time_ns)?;
        } else {
            let world = &self.world;
            self.states
                .publish_with(|s| fill_robot_state(world, s, time_ns, step))?;
        }
        let frame_due = self.depth_period_steps > 0 && step.is_multiple_of(self.depth_period_steps);
        if let (true, Some(depth)) = (frame_due, self.depth.as_mut()) {
            let sequence = self.frames;
            self.frames += 1;
            let base = self.world.scene().robot.base;
            let camera_world = self.world.camera_pose();
            depth.submit(RenderJob {
                shapes: self.world.render_shapes(),
                camera_world,
                camera_in_base: pose_message(&(base.inverse() * camera_world)),
                time_ns,
                sequence,
                seed: self.frame_seed ^ sequence.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            })?;
        }
        Ok(())
    }

    /// Takes one command (or none) and runs one step.
    fn step(&mut self, command: Option<JointCommand>) -> Result<(), ServerError> {
        match command {
            Some(c) => {
                self.summary.commands += 1;
                self.late_ticks = 0;
                self.take_sub_command(&c.gripper);
                self.take_arm_command(arm_command(&c));
            }
            None => {
                let moving = self.arm_in_motion();
                if self.last_arm.take().is_some() && moving && !self.config.lockstep {
                    tracing::warn!(
                        "no joint command for {} ms during a motion: arm held",
                        self.config.late_command_ticks
                    );
                }
            }
        }
        let had_fault = self.world.arm().fault.is_some();
        self.world.step();
        if let (false, Some(f)) = (had_fault, self.world.arm().fault) {
            self.summary.reflexes += 1;
            self.last_arm = None;
            self.status_dirty = true;
            tracing::warn!("arm reflex: {f}; motion refused until recovery");
        }
        if self.gripper.update(&self.world) {
            self.status_dirty = true;
        }
        self.summary.steps += 1;
        self.publish_step()
    }

    /// A commanded motion is under way (a client that left the arm at rest may stop sending).
    fn arm_in_motion(&self) -> bool {
        self.last_arm.is_some() && self.world.arm().dq.iter().any(|v| *v != 0.0)
    }

    fn take_arm_command(&mut self, command: ArmCommand) {
        match self.world.command_arm(command) {
            Ok(()) => {
                self.last_arm = Some(command);
                self.refusal_logged = false;
            }
            Err(e) => {
                // Logged once per refused stretch, not once per cycle.
                if !self.refusal_logged {
                    tracing::warn!("{e}");
                    self.refusal_logged = true;
                }
                self.summary.refused_commands += 1;
                self.last_arm = None;
            }
        }
    }

    fn take_sub_command(&mut self, command: &orl_messages::GripperCommand) {
        if command.action == GripperAction::Hold || *command == self.last_sub_command {
            return;
        }
        self.last_sub_command = *command;
        if let Some(c) = gripper_command(command) {
            match self.start_gripper(0, c) {
                Ok(()) => self.status_dirty = true,
                Err(e) => tracing::warn!("gripper sub-command refused: {e}"),
            }
        }
    }

    /// Starts a hand motion; a grasp first meets the knock fault while any is left.
    fn start_gripper(&mut self, request: u64, command: GripperCommand) -> Result<(), SimError> {
        if matches!(command, GripperCommand::Grasp { .. }) && self.knocks_left > 0 {
            self.knocks_left -= 1;
            match knock_target(&self.world) {
                Some((name, pose)) => {
                    tracing::warn!(
                        "fault injected: `{name}` knocked from between the fingers to ({:.3}, \
                         {:.3}) as the grasp starts ({} knock(s) left)",
                        pose.translation.x,
                        pose.translation.y,
                        self.knocks_left
                    );
                    self.world.set_body_pose(&name, &pose)?;
                }
                None => tracing::warn!("fault injection: no object between the fingers to knock"),
            }
        }
        self.gripper.start(&mut self.world, request, command)
    }

    /// Fault injection: moves an object as a person's nudge would (see
    /// [`SimWorld::displace_object`]); the next state and frame show it, the world is not
    /// stepped here (in lock-step it settles over the client's next steps).
    fn displace(&mut self, request: &Displacement) -> Result<(), String> {
        let name = request.object.as_str();
        let [dx, dy, dz] = request.offset;
        let moved = self
            .world
            .displace_object(name, nalgebra::Vector3::from(request.offset), request.yaw)
            .map_err(|e| e.to_string())?;
        let p = moved.to.translation.vector;
        tracing::info!(
            "displaced {name} by ({dx:.3}, {dy:.3}, {dz:.3}) m, yaw {:.3} rad: now at ({:.4}, \
             {:.4}, {:.4}), yaw {:.3} rad (lifted {:.1} mm to clear its contacts)",
            request.yaw,
            p.x,
            p.y,
            p.z,
            moved.to.rotation.euler_angles().2,
            moved.lift * 1e3
        );
        Ok(())
    }

    /// Handles every pending request; a lock-step gripper request runs to its end here.
    fn handle_requests(&mut self) -> Result<(), ServerError> {
        while let Some(sample) = self.requests.receive()? {
            let request = *sample.payload();
            drop(sample);
            let outcome = match request.kind {
                SimRequestKind::None => Err("empty request".to_owned()),
                SimRequestKind::RecoverArm => {
                    if let Some(f) = self.world.arm().fault {
                        tracing::info!("arm recovered from reflex: {f}");
                    }
                    self.world.recover_arm();
                    self.last_arm = None;
                    Ok(())
                }
                SimRequestKind::Gripper => match gripper_command(&request.gripper) {
                    None => Err("gripper request with action Hold".to_owned()),
                    Some(c) => self.start_gripper(request.id, c).map_err(|e| e.to_string()),
                },
                SimRequestKind::Displace => self.displace(&request.displace),
            };
            self.status.last_request = request.id;
            self.status.last_request_accepted = outcome.is_ok();
            self.status.last_request_error = match &outcome {
                Ok(()) => FixedString::default(),
                Err(e) => {
                    tracing::warn!("request {:#x} refused: {e}", request.id);
                    refusal(e)
                }
            };
            self.status.reflex = reflex_message(self.world.arm().fault.as_ref());
            self.status.gripper = self.gripper.status(&self.world);
            self.status.time_ns = self.now_ns();
            self.status.step = self.world.step_count();
            self.status_out.send_copy(self.status)?;
            self.status_dirty = false;
            if self.config.lockstep && outcome.is_ok() && request.kind == SimRequestKind::Gripper {
                // Nothing else steps a lock-step world while the hand moves: run the motion
                // here, the arm held still, as a blocking `franka::Gripper` call.
                let mut steps = 0;
                while self.gripper.is_running() && steps < MAX_GRIPPER_STEPS {
                    self.step(None)?;
                    steps += 1;
                }
            }
        }
        Ok(())
    }

    /// Serves until `stop` is set (by SIGINT/SIGTERM), then returns what the run did.
    pub fn run(&mut self, stop: &AtomicBool) -> Result<RunSummary, ServerError> {
        // The state of step 0 (and its frame), for clients that connect before any command.
        self.publish_step()?;
        tracing::info!(
            "serving {} ({}) in namespace {:?}",
            self.config.scenario.display(),
            if self.config.lockstep {
                "lock-step"
            } else {
                "real time, 1 kHz"
            },
            self.config.namespace
        );
        if self.config.lockstep {
            self.run_lockstep(stop)?;
        } else {
            self.run_real_time(stop)?;
        }
        let mut summary = std::mem::take(&mut self.summary);
        if let Some(depth) = self.depth.as_mut() {
            summary.frames_dropped = depth.dropped();
            summary.frames_published = depth.finish();
        }
        Ok(summary)
    }

    fn run_lockstep(&mut self, stop: &AtomicBool) -> Result<(), ServerError> {
        let mut idle_since = std::time::Instant::now();
        while !stop.load(Ordering::Relaxed) {
            self.handle_requests()?;
            if let Some(sample) = self.commands.wait_for_sample(IDLE_POLL)? {
                let command = *sample.payload();
                drop(sample);
                self.step(Some(command))?;
                idle_since = std::time::Instant::now();
            } else if idle_since.elapsed() >= LOCKSTEP_HEARTBEAT {
                self.publish_status_and_state(self.now_ns())?;
                idle_since = std::time::Instant::now();
            }
        }
        Ok(())
    }

    fn run_real_time(&mut self, stop: &AtomicBool) -> Result<(), ServerError> {
        if self.config.realtime_priority {
            // The simulated Panda's clock: on a shared host it must win the CPU over the
            // renderer, perception and the planner whenever a tick is due.
            match set_fifo(SIM_PRIORITY) {
                Ok(()) => tracing::info!("physics thread runs SCHED_FIFO {SIM_PRIORITY}"),
                Err(e) => tracing::warn!(
                    "SCHED_FIFO refused ({e}); the physics thread runs at normal priority, the \
                     renderer below it"
                ),
            }
        }
        let mut deadline = monotonic_ns() + PERIOD_NS;
        let mut last_wake: Option<u64> = None;
        let mut settle_left = SETTLE_TICKS;
        loop {
            if stop.load(Ordering::Relaxed) {
                // The world does not vanish under a moving arm: told to stop mid-motion it
                // steps on, on the commands of an executive that is braking, and holds the
                // arm as a Panda that lost its controller once they stop, until the arm is at
                // rest; the last state every client sees is the arm at rest.
                let moving = self.world.arm().dq.iter().any(|v| *v != 0.0);
                if !moving || settle_left == 0 {
                    break;
                }
                settle_left -= 1;
            }
            self.handle_requests()?;
            if let Some(followed) = &self.followed {
                // The arm is wherever the followed arm was last measured; a tick without a
                // new state carries it on at its last velocity (`SimWorld::follow_arm`).
                if let Some(state) = followed.latest()? {
                    let state = state.payload();
                    self.world.follow_arm(state.q, state.dq);
                    self.summary.followed_states += 1;
                }
                self.step(None)?;
            } else {
                // Commands are trajectory samples: one per tick, in order (a client clocked by
                // the states sends one per tick; after a late cycle it may queue one more).
                match self.commands.receive()?.map(|s| *s.payload()) {
                    Some(command) => self.step(Some(command))?,
                    None if self.arm_in_motion()
                        && self.late_ticks < self.config.late_command_ticks =>
                    {
                        self.late_ticks += 1;
                        self.summary.late_command_ticks += 1;
                    }
                    None => self.step(None)?,
                }
            }
            sleep_until_ns(deadline);
            let now = monotonic_ns();
            if let Some(prev) = last_wake {
                self.summary.periods.record(now - prev);
            }
            last_wake = Some(now);
            deadline += PERIOD_NS;
            if now >= deadline {
                // Late by whole periods: drop those ticks and keep the phase.
                let missed = (now - deadline) / PERIOD_NS + 1;
                self.summary.overruns += missed;
                deadline += missed * PERIOD_NS;
            }
        }
        Ok(())
    }
}
