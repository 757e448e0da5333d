//! The simulator's own services: the wire between the simulated devices and their drivers.
//!
//! orl-sim stands where the Panda and the D435 stand, so what it speaks is private to it and its
//! driver clients, exactly as FCI's UDP packets are private to the Franka backend: joint
//! commands in, robot states and depth frames out (on `orl/sim/...` names, the stack's own
//! `orl/robot_state`, `orl/joint_command` and `orl/depth_frame` being published by the
//! executive and orl-camera whatever the backend), plus requests (gripper motions, reflex
//! recovery, and for fault injection an object displaced as by a person's nudge) and a status (the arm's reflex, the gripper's progress) that a real Panda reports
//! through libfranka.
//!
//! They live here, not in `messages`, because only the simulator and its clients speak them;
//! orl-sim depends on this module so both ends build the same payloads.

use core::time::Duration;

use iceoryx2::prelude::{PlacementDefault, ZeroCopySend};
use orl_messages::{
    DepthFrame, FixedString, FixedStringError, GripperCommand, JointCommand, RobotState, Topic,
};

/// The simulated arm's measured state, one per step (deadline of the stack's `orl/robot_state`).
pub const SIM_ROBOT_STATE: Topic<RobotState> = Topic::new(
    "orl/sim/robot_state",
    orl_messages::services::ROBOT_STATE.deadline,
    1,
    4,
    1,
    4,
);

/// Joint commands to the simulated arm, one per cycle, from the executive's [`super::SimArm`].
pub const SIM_JOINT_COMMAND: Topic<JointCommand> = Topic::new(
    "orl/sim/joint_command",
    orl_messages::services::JOINT_COMMAND.deadline,
    0,
    4,
    1,
    2,
);

/// Frames of the simulated D435, read by orl-camera's [`super::SimCamera`].
pub const SIM_DEPTH_FRAME: Topic<DepthFrame> = Topic::new(
    "orl/sim/depth_frame",
    orl_messages::services::DEPTH_FRAME.deadline,
    1,
    2,
    1,
    4,
);

/// Requests to orl-sim from any client (arm, gripper, a regression suite's fault injector),
/// handled in arrival order.
pub const SIM_REQUEST: Topic<SimRequest> = Topic::new("orl/sim/request", None, 0, 16, 4, 4);

/// orl-sim's status: published after every handled request, on every change and at least
/// every [`STATUS_PERIOD_STEPS`] steps, always before the [`orl_messages::RobotState`] of the
/// same step (so a client that has a state also has the status that goes with it).
pub const SIM_STATUS: Topic<SimStatus> = Topic::new(
    "orl/sim/status",
    Some(Duration::from_millis(50)),
    1,
    8,
    1,
    8,
);

/// Steps between two status samples when nothing changes (10 ms in real time, well inside the
/// 50 ms deadline of [`SIM_STATUS`]).
pub const STATUS_PERIOD_STEPS: u64 = 10;

/// What a [`SimRequest`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum SimRequestKind {
    /// Nothing (a default sample).
    #[default]
    None = 0,
    /// Run [`SimRequest::gripper`] (a move or a grasp).
    Gripper = 1,
    /// Clear the arm's reflex, as `franka::Robot::automaticErrorRecovery`.
    RecoverArm = 2,
    /// Fault injection: move a scenario object by [`SimRequest::displace`] (simulation only;
    /// a real cell has no such request).
    Displace = 3,
}

/// Bytes of an object's scenario name a [`Displacement`] carries.
pub const OBJECT_NAME_CAPACITY: usize = 32;

/// An object moved as by a person's nudge: translated by `offset` and turned by `yaw` about
/// the world's vertical through its centre, its velocities zeroed. orl-sim refuses an unknown
/// name, an object held in the hand, and a pose that overlaps another body (it lifts the
/// object by the few mm that clear a resting contact, so it settles back).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct Displacement {
    /// The object's name in the scenario.
    pub object: FixedString<OBJECT_NAME_CAPACITY>,
    /// World (base) frame, m.
    pub offset: [f64; 3],
    /// About the world z axis, rad.
    pub yaw: f64,
}

/// One request to orl-sim. `id` is chosen by the client, unique across processes (see
/// [`next_request_id`]); the status names the last id handled.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct SimRequest {
    pub id: u64,
    pub kind: SimRequestKind,
    /// Read for [`SimRequestKind::Gripper`].
    pub gripper: GripperCommand,
    /// Read for [`SimRequestKind::Displace`].
    pub displace: Displacement,
}

impl SimRequest {
    /// Displaces `object` by `offset` (world frame, m), its orientation kept; an error when the
    /// name does not fit [`OBJECT_NAME_CAPACITY`]. `id`: see [`next_request_id`].
    pub fn displace(id: u64, object: &str, offset: [f64; 3]) -> Result<Self, FixedStringError> {
        Ok(Self {
            id,
            kind: SimRequestKind::Displace,
            displace: Displacement {
                object: FixedString::from_text(object)?,
                offset,
                yaw: 0.0,
            },
            ..Self::default()
        })
    }

    /// The same displacement, the object also turned by `yaw` rad about the world z axis.
    pub fn with_yaw(mut self, yaw: f64) -> Self {
        self.displace.yaw = yaw;
        self
    }
}

/// Which limit tripped the arm's reflex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum ReflexLimit {
    #[default]
    Position = 0,
    Velocity = 1,
    Acceleration = 2,
    Jerk = 3,
}

/// The arm's reflex, if tripped: orl-sim then holds the arm and refuses motion until a
/// [`SimRequestKind::RecoverArm`].
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct ArmReflex {
    pub active: bool,
    /// Joint index from 0.
    pub joint: u32,
    pub limit_kind: ReflexLimit,
    pub value: f64,
    pub limit: f64,
    /// Simulation step at which it tripped.
    pub step: u64,
}

impl core::fmt::Display for ArmReflex {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "joint {} {:?} {:.6} beyond limit {:.6} at step {}",
            self.joint + 1,
            self.limit_kind,
            self.value,
            self.limit,
            self.step
        )
    }
}

/// Where the hand stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub enum GripperPhase {
    /// At rest, holding nothing.
    #[default]
    Idle = 0,
    /// Moving to a width.
    Moving = 1,
    /// Closing in a grasp.
    Closing = 2,
    /// Both fingers hold a body.
    Holding = 3,
    /// The last grasp ended holding nothing: the fingers met, or one pressed on a body that
    /// did not give way and the hand stopped there.
    ClosedOnNothing = 4,
}

/// The hand's state and the gripper request it works on.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct GripperStatus {
    /// Total opening, m.
    pub width: f64,
    pub phase: GripperPhase,
    /// Id of the newest gripper request taken (0: none, or a sub-command of a JointCommand).
    pub request: u64,
    /// True once that request's motion has ended.
    pub done: bool,
}

/// One status sample of orl-sim.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct SimStatus {
    /// Same clock as the RobotState of this step.
    pub time_ns: u64,
    /// Steps run so far (= the RobotState sequence of this step).
    pub step: u64,
    pub lockstep: bool,
    pub reflex: ArmReflex,
    pub gripper: GripperStatus,
    /// Id of the newest request handled, and whether it was accepted.
    pub last_request: u64,
    pub last_request_accepted: bool,
    /// Why it was refused (empty when accepted).
    pub last_request_error: FixedString<128>,
    /// Real time: ticks lost so far because the loop ran late (see `RunSummary::overruns`).
    pub ticks_lost: u64,
    /// Real time: the longest wake-to-wake period so far, us.
    pub longest_period_us: u64,
}

macro_rules! placement_from_default {
    ($($t:ty),* $(,)?) => {$(
        impl PlacementDefault for $t {
            unsafe fn placement_default(ptr: *mut Self) {
                // SAFETY: the caller guarantees `ptr` is valid and aligned for `Self`.
                unsafe { ptr.write(<$t as Default>::default()) }
            }
        }
    )*};
}

placement_from_default!(
    SimRequestKind,
    Displacement,
    SimRequest,
    ReflexLimit,
    ArmReflex,
    GripperPhase,
    GripperStatus,
    SimStatus
);

/// A request id no other client uses: the process id in the high half, a process-wide counter
/// in the low half (so two clients in one process never collide either).
pub fn next_request_id() -> u64 {
    use core::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(1);
    (u64::from(std::process::id()) << 32) | u64::from(COUNTER.fetch_add(1, Ordering::Relaxed))
}
