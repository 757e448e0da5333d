//! Which topics are recorded and what each message says about itself: its own time stamp,
//! its publication counter, and its payload layout.

use orl_messages::layout::boxed_from_bytes;
use orl_messages::services::{self, Topic};
use orl_messages::{
    DepthFrame, ExecEvent, Heartbeat, JointCommand, LayoutError, PayloadLayout, Plan, PlanRequest,
    RawPayload, RobotState, SceneEstimate,
};

use crate::foxglove::{self, FoxgloveOut};

/// Message encoding of the raw channels: the payload's `#[repr(C)]` bytes.
pub const RAW_ENCODING: &str = "orl-repr-c";
/// Schema encoding of the raw channels: JSON naming the type, size, alignment and version.
pub const RAW_SCHEMA_ENCODING: &str = "orl-layout";

/// A payload recorded on its topic.
pub trait Recorded: RawPayload {
    const TOPIC: Topic<Self>;
    /// The message's own CLOCK_MONOTONIC time (capture, measurement, command), where it has one.
    fn stamp_ns(&self) -> Option<u64>;
    /// A counter its publisher raises by one per sample, where there is one: a gap is samples
    /// the recorder never saw.
    fn publication_sequence(&self) -> Option<u64>;
}

fn nonzero(t: u64) -> Option<u64> {
    (t != 0).then_some(t)
}

impl Recorded for RobotState {
    const TOPIC: Topic<Self> = services::ROBOT_STATE;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.time_ns)
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

impl Recorded for JointCommand {
    const TOPIC: Topic<Self> = services::JOINT_COMMAND;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.time_ns)
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

impl Recorded for DepthFrame {
    const TOPIC: Topic<Self> = services::DEPTH_FRAME;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.time_ns)
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

impl Recorded for SceneEstimate {
    const TOPIC: Topic<Self> = services::SCENE_ESTIMATE;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.capture_time_ns)
    }
    /// An estimate carries its frame's sequence, and perception skips frames by design.
    fn publication_sequence(&self) -> Option<u64> {
        None
    }
}

impl Recorded for PlanRequest {
    const TOPIC: Topic<Self> = services::PLAN_REQUEST;
    /// A request carries no time of its own: it is logged when it was received.
    fn stamp_ns(&self) -> Option<u64> {
        None
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

impl Recorded for Plan {
    const TOPIC: Topic<Self> = services::PLAN;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.time_ns)
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

impl Recorded for ExecEvent {
    const TOPIC: Topic<Self> = services::EXEC_EVENT;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.time_ns)
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

impl Recorded for Heartbeat {
    const TOPIC: Topic<Self> = services::LAUNCHER_HEARTBEAT;
    fn stamp_ns(&self) -> Option<u64> {
        nonzero(self.time_ns)
    }
    fn publication_sequence(&self) -> Option<u64> {
        Some(self.sequence)
    }
}

/// One recorded topic, type-erased for the writer.
pub struct TopicInfo {
    /// Service name without the run's namespace, e.g. "orl/robot_state": the raw channel's topic.
    pub name: &'static str,
    pub layout: fn() -> PayloadLayout,
    /// The payload's bytes to its viewer messages.
    pub(crate) foxglove: fn(&[u8], u64, &mut FoxgloveOut) -> Result<(), LayoutError>,
}

fn convert<T: Recorded + foxglove::FoxgloveOf>(
    bytes: &[u8],
    log_ns: u64,
    out: &mut FoxgloveOut,
) -> Result<(), LayoutError> {
    boxed_from_bytes::<T>(bytes)?.foxglove(log_ns, out);
    Ok(())
}

const fn info<T: Recorded + foxglove::FoxgloveOf>() -> TopicInfo {
    TopicInfo {
        name: T::TOPIC.name,
        layout: PayloadLayout::of::<T>,
        foxglove: convert::<T>,
    }
}

/// Every recorded topic, in `services::all()`'s order; the index is the writer's topic id.
pub const TOPICS: [TopicInfo; 8] = [
    info::<RobotState>(),
    info::<JointCommand>(),
    info::<DepthFrame>(),
    info::<SceneEstimate>(),
    info::<PlanRequest>(),
    info::<Plan>(),
    info::<ExecEvent>(),
    info::<Heartbeat>(),
];

/// Index of `T`'s topic in [`TOPICS`].
pub(crate) fn topic_index<T: Recorded>() -> usize {
    TOPICS
        .iter()
        .position(|t| t.name == T::TOPIC.name)
        .expect("every Recorded type is in TOPICS")
}
