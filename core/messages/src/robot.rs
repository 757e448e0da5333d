//! Arm state and commands exchanged at 1 kHz between the executive and the arm (or simulator).

use iceoryx2::prelude::ZeroCopySend;

use crate::placement::placement_from_default;
use crate::pose::Pose;

/// Number of arm joints of the Panda.
pub const JOINTS: usize = 7;

/// One sample of the measured arm and hand state.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct RobotState {
    /// CLOCK_MONOTONIC time of the measurement, ns (see [`crate::clock`]).
    pub time_ns: u64,
    pub sequence: u64,
    /// Joint positions, rad.
    pub q: [f64; JOINTS],
    /// Joint velocities, rad/s.
    pub dq: [f64; JOINTS],
    /// Measured joint torques, Nm.
    pub tau: [f64; JOINTS],
    /// Tool centre point in the robot base frame.
    pub tcp: Pose,
    /// Total opening of the hand, m.
    pub gripper_width: f64,
}

/// How the values of a [`JointCommand`] are meant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum CommandMode {
    /// Joint positions, rad.
    #[default]
    Position = 0,
    /// Joint velocities, rad/s.
    Velocity = 1,
}

/// What the hand should do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum GripperAction {
    /// Keep doing what it does.
    #[default]
    Hold = 0,
    /// Move the fingers to `width` at `speed`.
    Move = 1,
    /// Close towards `width` until `force` is reached.
    Grasp = 2,
}

/// A hand command; widths are the total opening in m.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct GripperCommand {
    pub action: GripperAction,
    pub width: f64,
    /// m/s
    pub speed: f64,
    /// N, used by [`GripperAction::Grasp`].
    pub force: f64,
}

/// One 1 kHz arm command.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct JointCommand {
    /// CLOCK_MONOTONIC time the command is meant for, ns.
    pub time_ns: u64,
    pub sequence: u64,
    pub mode: CommandMode,
    pub values: [f64; JOINTS],
    pub gripper: GripperCommand,
}

placement_from_default!(
    RobotState,
    CommandMode,
    GripperAction,
    GripperCommand,
    JointCommand
);

crate::layout::payload_enum!(
    CommandMode => [CommandMode::Position, CommandMode::Velocity],
    GripperAction => [GripperAction::Hold, GripperAction::Move, GripperAction::Grasp],
);

impl crate::layout::RawPayload for RobotState {
    fn check_enums(_: &[u8]) -> Result<(), crate::layout::LayoutError> {
        Ok(())
    }
}

impl crate::layout::RawPayload for JointCommand {
    fn check_enums(bytes: &[u8]) -> Result<(), crate::layout::LayoutError> {
        use crate::layout::check_enum;
        use core::mem::offset_of;
        check_enum::<Self, CommandMode>(bytes, offset_of!(Self, mode), "mode")?;
        check_enum::<Self, GripperAction>(
            bytes,
            offset_of!(Self, gripper) + offset_of!(GripperCommand, action),
            "gripper.action",
        )
    }
}
