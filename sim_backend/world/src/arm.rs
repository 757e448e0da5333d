//! The simulated arm's joint state and how it takes 1 kHz commands, Franka-style.
//!
//! The Franka aborts a motion whose commanded positions, velocities, accelerations or jerks
//! (as finite differences over the 1 ms cycle) break a limit. The simulated arm does the same,
//! so that a command stream that runs here also passes the real robot's reflexes.

use orl_robot_model::{DOF, JointLimits, JointVector};
use serde::{Deserialize, Serialize};

use crate::error::{ArmFault, LimitKind, SimError};

/// One cycle's command, as the Franka takes them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", content = "values", rename_all = "snake_case")]
pub enum ArmCommand {
    /// Joint positions to reach at the end of this cycle, rad.
    Position(JointVector),
    /// Joint velocities to hold over this cycle, rad/s.
    Velocity(JointVector),
}

/// Relative slack on the datasheet limits, for the rounding of finite differences.
const LIMIT_SLACK: f64 = 1e-3;

/// Joint state with the history the limit checks need.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmState {
    pub q: JointVector,
    pub dq: JointVector,
    pub ddq: JointVector,
    pub fault: Option<ArmFault>,
    limits: JointLimits,
}

fn checked(value: f64, limit: f64) -> bool {
    value.abs() <= limit * (1.0 + LIMIT_SLACK) + 1e-9
}

impl ArmState {
    pub fn new(q: JointVector, limits: JointLimits) -> Self {
        Self {
            q,
            dq: [0.0; DOF],
            ddq: [0.0; DOF],
            fault: None,
            limits,
        }
    }

    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }

    /// Refuses non-finite values before anything moves.
    pub fn validate(command: &ArmCommand) -> Result<(), SimError> {
        let (ArmCommand::Position(v) | ArmCommand::Velocity(v)) = command;
        match v.iter().position(|x| !x.is_finite()) {
            Some(joint) => Err(SimError::NotFinite {
                joint,
                value: v[joint],
            }),
            None => Ok(()),
        }
    }

    /// Advances one cycle of `dt` seconds under `command`; `None` holds still.
    /// A command that breaks a limit raises a reflex: the arm stops where it is.
    pub fn advance(&mut self, command: Option<&ArmCommand>, dt: f64, step: u64) {
        if self.fault.is_some() {
            return;
        }
        let (q, dq) = match command {
            None => (self.q, [0.0; DOF]),
            Some(ArmCommand::Position(target)) => (
                *target,
                std::array::from_fn(|i| (target[i] - self.q[i]) / dt),
            ),
            Some(ArmCommand::Velocity(v)) => (std::array::from_fn(|i| self.q[i] + v[i] * dt), *v),
        };
        let ddq: JointVector = std::array::from_fn(|i| (dq[i] - self.dq[i]) / dt);
        let l = &self.limits;
        for i in 0..DOF {
            let jerk = (ddq[i] - self.ddq[i]) / dt;
            let fault = |kind, value, limit| ArmFault {
                joint: i,
                kind,
                value,
                limit,
                step,
            };
            let broken = if q[i] < l.position_min[i] || q[i] > l.position_max[i] {
                let limit = if q[i] < l.position_min[i] {
                    l.position_min[i]
                } else {
                    l.position_max[i]
                };
                Some(fault(LimitKind::Position, q[i], limit))
            } else if !checked(dq[i], l.velocity[i]) {
                Some(fault(LimitKind::Velocity, dq[i], l.velocity[i]))
            } else if !checked(ddq[i], l.acceleration[i]) {
                Some(fault(LimitKind::Acceleration, ddq[i], l.acceleration[i]))
            } else if !checked(jerk, l.jerk[i]) {
                Some(fault(LimitKind::Jerk, jerk, l.jerk[i]))
            } else {
                None
            };
            if let Some(f) = broken {
                // The real arm brakes; the simulated one holds its last good configuration.
                self.fault = Some(f);
                self.dq = [0.0; DOF];
                self.ddq = [0.0; DOF];
                return;
            }
        }
        self.q = q;
        self.dq = dq;
        self.ddq = ddq;
    }

    /// Takes a measured state of the arm this one follows, unchecked (its reflexes are its
    /// own); the acceleration is the difference of the velocities over `dt`.
    pub fn follow(&mut self, q: JointVector, dq: JointVector, dt: f64) {
        self.ddq = std::array::from_fn(|i| (dq[i] - self.dq[i]) / dt);
        self.q = q;
        self.dq = dq;
    }

    /// Clears a reflex, as `franka::Robot::automaticErrorRecovery` does.
    pub fn recover(&mut self) {
        self.fault = None;
        self.dq = [0.0; DOF];
        self.ddq = [0.0; DOF];
    }
}
