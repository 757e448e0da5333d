//! Which gripper motion orl-sim is running and when it has ended, read from the world's hand.

use orl_drivers::sim_client::protocol::{GripperPhase, GripperStatus};
use orl_sim_world::{GraspOutcome, GripperCommand, SimError, SimWorld};

/// Width difference below which a move has arrived, m (the hand lands on its target exactly;
/// this only absorbs rounding).
const ARRIVED: f64 = 1e-12;

/// The hand motion in progress and the request it serves.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperTask {
    /// The request id (0 for a sub-command of a JointCommand).
    request: u64,
    motion: Option<GripperCommand>,
    done: bool,
}

impl GripperTask {
    /// Starts `command` in `world` on behalf of request `request`.
    pub fn start(
        &mut self,
        world: &mut SimWorld,
        request: u64,
        command: GripperCommand,
    ) -> Result<(), SimError> {
        world.command_gripper(command)?;
        *self = Self {
            request,
            motion: Some(command),
            done: false,
        };
        Ok(())
    }

    pub fn is_running(&self) -> bool {
        self.motion.is_some() && !self.done
    }

    /// Call after each step; true when the motion ended in that step.
    pub fn update(&mut self, world: &SimWorld) -> bool {
        if self.done {
            return false;
        }
        let ended = match self.motion {
            None => return false,
            Some(GripperCommand::Move { width, .. }) => {
                (world.gripper_width() - width).abs() <= ARRIVED
            }
            Some(GripperCommand::Grasp { .. }) => {
                let ended = !matches!(world.grasp_outcome(), Some(GraspOutcome::Closing));
                if ended {
                    log_grasp(world.grasp_outcome());
                }
                ended
            }
        };
        self.done = ended;
        ended
    }

    pub fn status(&self, world: &SimWorld) -> GripperStatus {
        let phase = if world.held_body().is_some() {
            GripperPhase::Holding
        } else {
            match (self.motion, self.done) {
                (Some(GripperCommand::Move { .. }), false) => GripperPhase::Moving,
                (Some(GripperCommand::Grasp { .. }), false) => GripperPhase::Closing,
                (Some(GripperCommand::Grasp { .. }), true)
                    if matches!(
                        world.grasp_outcome(),
                        Some(GraspOutcome::ClosedOnNothing { .. } | GraspOutcome::Blocked { .. })
                    ) =>
                {
                    GripperPhase::ClosedOnNothing
                }
                _ => GripperPhase::Idle,
            }
        };
        GripperStatus {
            width: world.gripper_width(),
            phase,
            request: self.request,
            done: self.motion.is_none() || self.done,
        }
    }
}

/// Once per grasp, what the fingers closed on and at what opening: a grasp the executive
/// calls missed is then told apart in the run's log (nothing between the pads, or a body held
/// at an opening outside the grasp's window).
fn log_grasp(outcome: Option<&GraspOutcome>) {
    match outcome {
        Some(GraspOutcome::Holding { body, width }) => {
            tracing::info!("grasp: the fingers hold `{body}` at {:.1} mm", width * 1e3)
        }
        Some(GraspOutcome::ClosedOnNothing { width }) => {
            tracing::info!(
                "grasp: the fingers closed on nothing ({:.1} mm)",
                width * 1e3
            )
        }
        Some(GraspOutcome::Blocked { body, width }) => {
            tracing::info!(
                "grasp: a finger pressed on `{body}`, which did not give way, at {:.1} mm: \
                 the hand stopped holding nothing",
                width * 1e3
            )
        }
        _ => {}
    }
}
