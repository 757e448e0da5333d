//! Fixed-size, zero-copy message types of the orl processes, the names and deadlines of their
//! services, and the one IPC entry point they all use.
//!
//! The stack runs as separate processes (camera capture, perception, planner, executive,
//! simulator) that exchange data only through iceoryx2 shared memory. Every payload here is a
//! `#[repr(C)]`, self-contained struct with fixed capacities (no `String`, `Vec` or pointer), so
//! a subscriber reads it in place. This crate must never depend on other orl crates, on a math
//! library or on anything that allocates inside a payload: it is the contract between
//! processes, and both sides of a contract must be able to build it alone.

pub mod bounded;
pub mod clock;
pub mod depth;
pub mod exec;
pub mod fixed_string;
pub mod heartbeat;
pub mod ipc;
pub mod layout;
pub mod placement;
pub mod plan;
pub mod pose;
pub mod robot;
pub mod scene;
pub mod services;

pub use bounded::CapacityError;
pub use depth::{
    CameraIntrinsics, DEPTH_MAX_HEIGHT, DEPTH_MAX_PIXELS, DEPTH_MAX_WIDTH, DepthFrame,
};
pub use exec::{ExecEvent, ExecEventKind, ExecFault};
pub use fixed_string::{FixedString, FixedStringError};
pub use heartbeat::Heartbeat;
pub use ipc::{Ipc, IpcError, TopicPublisher, TopicSubscriber};
pub use layout::{LayoutError, PayloadLayout, RawPayload};
pub use placement::boxed_default;
pub use plan::{Plan, PlanOutcome, PlanRequest, PlannedAction, RequestKind, SkillCall};
pub use pose::Pose;
pub use robot::{CommandMode, GripperAction, GripperCommand, JOINTS, JointCommand, RobotState};
pub use scene::{ObjectEstimate, SceneEstimate, ShapeClass, TableEdge, TablePlane};
pub use services::Topic;
