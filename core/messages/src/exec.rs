//! What the executive reports while it runs a plan.

use iceoryx2::prelude::ZeroCopySend;

use crate::fixed_string::FixedString;
use crate::placement::placement_from_default;

/// Kind of an [`ExecEvent`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum ExecEventKind {
    /// Execution of a plan began.
    #[default]
    Started = 0,
    ActionStarted = 1,
    ActionDone = 2,
    /// A new scene estimate was taken into account.
    Observed = 3,
    Failed = 4,
    /// The arm was brought to rest (on request or after a refusal).
    Stopped = 5,
    /// A periodic input missed its deadline.
    Watchdog = 6,
    /// Every action of the plan is done and the arm is at rest.
    Finished = 7,
    /// A grasp held nothing (fault `GraspMissed`): the hand opened again and the arm backed
    /// out along the approach to where it began, and is at rest there, clear of the scene;
    /// the rest of the plan is abandoned. The caller may observe and plan again.
    BackedOut = 8,
}

/// What went wrong, on a Failed, Stopped or Watchdog event: the classes a tally of runs counts
/// (the message says the rest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum ExecFault {
    #[default]
    None = 0,
    /// SafeArm refused a command (a limit would have been broken) and braked.
    Refused = 1,
    /// The arm driver failed or its state fell silent (a robot's reflex among them).
    Arm = 2,
    /// The launcher's heartbeat missed its deadline.
    Heartbeat = 3,
    /// The hand failed.
    Gripper = 4,
    /// A grasp closed without holding anything inside its tolerance.
    GraspMissed = 5,
    /// The arm was not where the plan starts.
    StartMismatch = 6,
    /// The plan was refused before any motion (invalid, or another one was executing).
    PlanRefused = 7,
    /// Stopped on request (SIGINT/SIGTERM).
    Requested = 8,
    /// The brake could not bring the arm to rest.
    NotAtRest = 9,
}

/// One executive event.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct ExecEvent {
    /// CLOCK_MONOTONIC, ns.
    pub time_ns: u64,
    pub sequence: u64,
    pub kind: ExecEventKind,
    /// Index into the plan's actions; `u32::MAX` when the event is not about one action.
    pub action_index: u32,
    pub fault: ExecFault,
    pub message: FixedString<128>,
}

placement_from_default!(ExecEventKind, ExecFault, ExecEvent);

crate::layout::payload_enum!(
    ExecEventKind => [
        ExecEventKind::Started,
        ExecEventKind::ActionStarted,
        ExecEventKind::ActionDone,
        ExecEventKind::Observed,
        ExecEventKind::Failed,
        ExecEventKind::Stopped,
        ExecEventKind::Watchdog,
        ExecEventKind::Finished,
        ExecEventKind::BackedOut,
    ],
    ExecFault => [
        ExecFault::None,
        ExecFault::Refused,
        ExecFault::Arm,
        ExecFault::Heartbeat,
        ExecFault::Gripper,
        ExecFault::GraspMissed,
        ExecFault::StartMismatch,
        ExecFault::PlanRefused,
        ExecFault::Requested,
        ExecFault::NotAtRest,
    ],
);

impl crate::layout::RawPayload for ExecEvent {
    fn check_enums(bytes: &[u8]) -> Result<(), crate::layout::LayoutError> {
        use crate::layout::check_enum;
        use core::mem::offset_of;
        check_enum::<Self, ExecEventKind>(bytes, offset_of!(Self, kind), "kind")?;
        check_enum::<Self, ExecFault>(bytes, offset_of!(Self, fault), "fault")
    }
}
