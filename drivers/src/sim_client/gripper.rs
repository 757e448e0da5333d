//! [`SimGripper`]: orl-sim's hand behind [`GripperDriver`].

use std::time::{Duration, Instant};

use orl_messages::clock::monotonic_ns;
use orl_messages::{GripperAction, GripperCommand, Ipc, IpcError, TopicPublisher, TopicSubscriber};
use orl_robot_model::limits::GripperLimits;

use super::protocol::{
    GripperPhase, SIM_REQUEST, SIM_STATUS, SimRequest, SimRequestKind, SimStatus, next_request_id,
};
use super::{SimClientConfig, next_sample, silent};
use crate::gripper::{Grasp, GripperDriver, GripperError, GripperState, check_grasp, check_move};

/// Slack on a motion's nominal duration before the client gives up on it.
const MOTION_MARGIN: Duration = Duration::from_secs(2);

fn ipc_error(e: IpcError) -> GripperError {
    GripperError::Backend(e.to_string())
}

/// The simulated Franka Hand. Each call sends one request to orl-sim and blocks until the
/// status reports its motion ended; while it waits, a status gap longer than
/// `status_timeout` is reported as a silent server.
#[derive(Debug)]
pub struct SimGripper {
    config: SimClientConfig,
    limits: GripperLimits,
    requests: TopicPublisher<SimRequest>,
    status: TopicSubscriber<SimStatus>,
    latest: SimStatus,
    /// Dropped last, after its ports.
    _ipc: Ipc,
}

impl SimGripper {
    /// Opens the client and waits (up to `config.connect_timeout`) for orl-sim's status;
    /// commands are checked against the Franka Hand's limits.
    pub fn connect(config: &SimClientConfig) -> Result<Self, GripperError> {
        let ipc = Ipc::builder("orl-sim-gripper-client")
            .namespace(&config.namespace)
            .open()
            .map_err(ipc_error)?;
        let requests = ipc.publisher(&SIM_REQUEST).map_err(ipc_error)?;
        let status = ipc.subscriber(&SIM_STATUS).map_err(ipc_error)?;
        let latest = next_sample(&status, config.connect_timeout, |_| true)
            .map_err(ipc_error)?
            .ok_or_else(|| {
                GripperError::Backend(silent(status.service(), config.connect_timeout, "status"))
            })?;
        Ok(Self {
            config: config.clone(),
            limits: GripperLimits::franka_hand(),
            requests,
            status,
            latest,
            _ipc: ipc,
        })
    }

    /// The newest status received.
    pub fn status(&self) -> &SimStatus {
        &self.latest
    }

    /// Sends `command` and waits until orl-sim reports it done (or refused).
    fn run(&mut self, command: GripperCommand) -> Result<SimStatus, GripperError> {
        let id = next_request_id();
        self.requests
            .send_copy(SimRequest {
                id,
                kind: SimRequestKind::Gripper,
                gripper: command,
                ..SimRequest::default()
            })
            .map_err(ipc_error)?;
        let travel = (command.width - self.latest.gripper.width).abs();
        let limit = Duration::from_secs_f64(travel / command.speed.max(1e-4)) + MOTION_MARGIN;
        let start = Instant::now();
        let gap = self.config.status_timeout;
        loop {
            let finished = |s: &SimStatus| {
                s.last_request == id
                    && (!s.last_request_accepted || (s.gripper.request == id && s.gripper.done))
            };
            let status = next_sample(&self.status, gap, |_| true)
                .map_err(ipc_error)?
                .ok_or_else(|| {
                    GripperError::Backend(silent(self.status.service(), gap, "status"))
                })?;
            self.latest = status;
            if finished(&status) {
                if !status.last_request_accepted {
                    return Err(GripperError::Backend(format!(
                        "orl-sim refused the gripper command: {}",
                        status.last_request_error.as_str()
                    )));
                }
                return Ok(status);
            }
            if start.elapsed() > limit {
                return Err(GripperError::Backend(format!(
                    "gripper motion to {} m did not end within {:.1} s",
                    command.width,
                    limit.as_secs_f64()
                )));
            }
        }
    }
}

impl GripperDriver for SimGripper {
    fn move_to(&mut self, width: f64, speed: f64) -> Result<(), GripperError> {
        check_move(width, speed, &self.limits)?;
        self.run(GripperCommand {
            action: GripperAction::Move,
            width,
            speed,
            force: 0.0,
        })
        .map(|_| ())
    }

    /// Held when both fingers rest on a body and the opening lies in the grasp's window.
    fn grasp(&mut self, grasp: &Grasp) -> Result<bool, GripperError> {
        check_grasp(grasp, &self.limits)?;
        let status = self.run(GripperCommand {
            action: GripperAction::Grasp,
            width: grasp.width,
            speed: grasp.speed,
            force: grasp.force,
        })?;
        let w = status.gripper.width;
        Ok(status.gripper.phase == GripperPhase::Holding
            && w >= grasp.width - grasp.epsilon_inner
            && w <= grasp.width + grasp.epsilon_outer)
    }

    fn read_state(&mut self) -> Result<GripperState, GripperError> {
        if let Some(s) = self.status.latest().map_err(ipc_error)? {
            self.latest = *s.payload();
        }
        let gap = self.config.status_timeout;
        // Real-time status carries CLOCK_MONOTONIC: a buffered old sample is no sign of life.
        let age_ns = monotonic_ns().saturating_sub(self.latest.time_ns);
        if !self.config.lockstep && age_ns > gap.as_nanos() as u64 {
            return Err(GripperError::Backend(silent(
                self.status.service(),
                gap,
                "status",
            )));
        }
        Ok(GripperState {
            width: self.latest.gripper.width,
            grasped: self.latest.gripper.phase == GripperPhase::Holding,
        })
    }
}
