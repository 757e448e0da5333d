//! [`SimArm`]: orl-sim's arm behind [`ArmDriver`].

use orl_messages::clock::monotonic_ns;
use orl_messages::{
    CommandMode, GripperCommand, Ipc, IpcError, JointCommand, RobotState, TopicPublisher,
    TopicSubscriber,
};
use orl_robot_model::limits::{DOF, JointLimits};

use super::protocol::{
    ArmReflex, SIM_JOINT_COMMAND, SIM_REQUEST, SIM_ROBOT_STATE, SIM_STATUS, SimRequest,
    SimRequestKind, SimStatus,
};
use super::{SimClientConfig, next_sample, silent};
use crate::arm::{ArmCommand, ArmDriver, ArmError, CYCLE_S};
use crate::control_log::ControlLog;
use crate::safety::envelope::{JointEnvelope, envelopes};
use crate::safety::motion::JointMotion;
use crate::safety::stopping::{MAX_STOP_CYCLES, stop_step};

/// Measured speed below which a joint counts as at rest after a stop, rad/s.
const REST_SPEED: f64 = 1e-6;

fn backend(reason: String) -> ArmError {
    ArmError::Backend {
        reason,
        log: ControlLog::default(),
    }
}

fn ipc_error(e: IpcError) -> ArmError {
    backend(e.to_string())
}

/// The simulated arm: one [`JointCommand`] per [`ArmDriver::send`], the newest
/// [`RobotState`] from [`ArmDriver::read_state`].
///
/// Use it through [`crate::SafeArm`] like any backend. It also follows orl-sim's status: once
/// the simulated reflex trips, every `send` fails naming the limit until [`SimArm::recover`].
/// Not `Send`: iceoryx2 ports stay on the thread that opened them (the control thread).
#[derive(Debug)]
pub struct SimArm {
    config: SimClientConfig,
    commands: TopicPublisher<JointCommand>,
    states: TopicSubscriber<RobotState>,
    status: TopicSubscriber<SimStatus>,
    requests: TopicPublisher<SimRequest>,
    latest: RobotState,
    reflex: ArmReflex,
    sequence: u64,
    /// The motion commanded so far (for [`ArmDriver::stop`]); `None` before the first command.
    commanded: Option<[JointMotion; DOF]>,
    mode: CommandMode,
    envelopes: [JointEnvelope; DOF],
    /// Dropped last, after its ports.
    _ipc: Ipc,
}

impl SimArm {
    /// Opens the client and waits (up to `config.connect_timeout`) for orl-sim's first state.
    /// Stops are braked within the Panda's datasheet limits.
    pub fn connect(config: &SimClientConfig) -> Result<Self, ArmError> {
        Self::with_limits(config, &JointLimits::panda())
    }

    /// As [`SimArm::connect`], braking [`ArmDriver::stop`] within `limits`.
    pub fn with_limits(config: &SimClientConfig, limits: &JointLimits) -> Result<Self, ArmError> {
        let ipc = Ipc::builder("orl-sim-arm-client")
            .namespace(&config.namespace)
            .open()
            .map_err(ipc_error)?;
        let commands = ipc.publisher(&SIM_JOINT_COMMAND).map_err(ipc_error)?;
        let states = ipc.subscriber(&SIM_ROBOT_STATE).map_err(ipc_error)?;
        let status = ipc.subscriber(&SIM_STATUS).map_err(ipc_error)?;
        let requests = ipc.publisher(&SIM_REQUEST).map_err(ipc_error)?;
        let first = next_sample(&states, config.connect_timeout, |_| true)
            .map_err(ipc_error)?
            .ok_or_else(|| backend(silent(states.service(), config.connect_timeout, "state")))?;
        let mut arm = Self {
            config: config.clone(),
            commands,
            states,
            status,
            requests,
            latest: first,
            reflex: ArmReflex::default(),
            sequence: 0,
            commanded: None,
            mode: CommandMode::Position,
            envelopes: envelopes(limits),
            _ipc: ipc,
        };
        arm.drain_states()?;
        arm.poll_status()?;
        Ok(arm)
    }

    pub fn config(&self) -> &SimClientConfig {
        &self.config
    }

    /// The reflex orl-sim reports, if tripped.
    pub fn reflex(&mut self) -> Result<Option<ArmReflex>, ArmError> {
        self.poll_status()?;
        Ok(self.reflex.active.then_some(self.reflex))
    }

    /// Clears a tripped reflex (as `franka::Robot::automaticErrorRecovery`); the arm is held
    /// where it stopped and the next command starts a new motion from there.
    pub fn recover(&mut self) -> Result<(), ArmError> {
        let id = super::protocol::next_request_id();
        self.requests
            .send_copy(SimRequest {
                id,
                kind: SimRequestKind::RecoverArm,
                ..SimRequest::default()
            })
            .map_err(ipc_error)?;
        let timeout = self.config.status_timeout;
        let done = next_sample(&self.status, timeout, |s| s.last_request == id)
            .map_err(ipc_error)?
            .ok_or_else(|| backend(silent(self.status.service(), timeout, "status")))?;
        self.reflex = done.reflex;
        self.commanded = None;
        if done.reflex.active {
            return Err(backend(format!(
                "orl-sim kept the reflex after recovery: {}",
                done.reflex
            )));
        }
        Ok(())
    }

    fn poll_status(&mut self) -> Result<(), ArmError> {
        if let Some(s) = self.status.latest().map_err(ipc_error)? {
            self.reflex = s.payload().reflex;
        }
        Ok(())
    }

    fn drain_states(&mut self) -> Result<(), ArmError> {
        if let Some(s) = self.states.latest().map_err(ipc_error)? {
            self.latest = *s.payload();
        }
        Ok(())
    }

    fn check_reflex(&mut self) -> Result<(), ArmError> {
        self.poll_status()?;
        if self.reflex.active {
            return Err(backend(format!(
                "orl-sim arm stopped by its reflex ({}); call SimArm::recover",
                self.reflex
            )));
        }
        Ok(())
    }

    /// In real time, a state older than the timeout means the server stopped publishing
    /// (judged by its CLOCK_MONOTONIC stamp: a buffered old sample is no sign of life).
    fn check_fresh(&self) -> Result<(), ArmError> {
        let timeout = self.config.state_timeout;
        let age_ns = monotonic_ns().saturating_sub(self.latest.time_ns);
        if !self.config.lockstep && age_ns > timeout.as_nanos() as u64 {
            return Err(backend(silent(self.states.service(), timeout, "state")));
        }
        Ok(())
    }

    fn measured_motion(&self) -> [JointMotion; DOF] {
        std::array::from_fn(|i| JointMotion {
            q: self.latest.q[i],
            v: self.latest.dq[i],
            a: 0.0,
        })
    }
}

impl ArmDriver for SimArm {
    fn read_state(&mut self) -> Result<RobotState, ArmError> {
        self.drain_states()?;
        self.check_fresh()?;
        Ok(self.latest)
    }

    /// Publishes the command and waits for the state of the next step.
    fn send(&mut self, command: &ArmCommand) -> Result<(), ArmError> {
        self.check_reflex()?;
        self.drain_states()?;
        let answered = self.latest.sequence;
        self.sequence += 1;
        let time_ns = if self.config.lockstep {
            // The simulated time the command is meant for: the end of the next step.
            self.latest.time_ns + (CYCLE_S * 1e9) as u64
        } else {
            monotonic_ns()
        };
        let values = *command.values();
        self.commands
            .send_copy(JointCommand {
                time_ns,
                sequence: self.sequence,
                mode: command.mode(),
                values,
                gripper: GripperCommand::default(),
            })
            .map_err(ipc_error)?;
        let from = self.commanded.unwrap_or_else(|| self.measured_motion());
        self.commanded = Some(std::array::from_fn(|j| {
            from[j].advance(command.mode(), values[j]).0
        }));
        self.mode = command.mode();
        // Lock-step: orl-sim steps once per command and publishes that step's state. Real
        // time: the command is taken at the next 1 kHz tick. Either way the first state newer
        // than the one held before sending ends the cycle, so the caller's loop is clocked by
        // the simulator as a libfranka control loop is by the robot.
        let timeout = self.config.state_timeout;
        let state = next_sample(&self.states, timeout, |s| s.sequence > answered)
            .map_err(ipc_error)?
            .ok_or_else(|| backend(silent(self.states.service(), timeout, "state")))?;
        self.latest = state;
        // The status of a step goes out before its state: a reflex this command caused shows.
        self.check_reflex()
    }

    /// Brakes the commanded motion to rest within the limits (one command per cycle, each
    /// clocked by the simulator's state), then waits until the measured arm is still.
    fn stop(&mut self) -> Result<(), ArmError> {
        let mut motion = self.commanded.unwrap_or_else(|| self.measured_motion());
        let mut cycles = 0;
        while !motion.iter().all(JointMotion::is_at_rest) {
            if cycles > MAX_STOP_CYCLES {
                return Err(backend(format!(
                    "the arm did not come to rest within {MAX_STOP_CYCLES} cycles"
                )));
            }
            motion =
                std::array::from_fn(|j| stop_step(&motion[j], self.mode, &self.envelopes[j]).0);
            let command = match self.mode {
                CommandMode::Position => ArmCommand::Position(std::array::from_fn(|i| motion[i].q)),
                CommandMode::Velocity => ArmCommand::Velocity(std::array::from_fn(|i| motion[i].v)),
            };
            self.send(&command)?;
            cycles += 1;
        }
        self.commanded = None;
        let timeout = self.config.state_timeout;
        let still = |s: &RobotState| s.dq.iter().all(|v| v.abs() < REST_SPEED);
        if still(&self.latest) {
            return Ok(());
        }
        let state = next_sample(&self.states, timeout * 4, still)
            .map_err(ipc_error)?
            .ok_or_else(|| backend(silent(self.states.service(), timeout * 4, "state at rest")))?;
        self.latest = state;
        Ok(())
    }
}
