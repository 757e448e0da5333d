//! Every service of the stack, as data: its name, payload type, deadline and buffer sizes.
//!
//! A periodic service has a deadline: the longest gap between two samples a subscriber accepts
//! before its wait set reports a miss (about five periods for the 1 kHz arm loop, three frames
//! for the 30 fps camera). Publishers never check deadlines; subscribers do.

use core::marker::PhantomData;
use core::time::Duration;

use crate::depth::DepthFrame;
use crate::exec::ExecEvent;
use crate::heartbeat::Heartbeat;
use crate::plan::{Plan, PlanRequest};
use crate::robot::{JointCommand, RobotState};
use crate::scene::SceneEstimate;

/// A publish-subscribe service carrying payload `T`, plus the event service of the same name
/// that wakes its subscribers.
pub struct Topic<T> {
    /// Service name, e.g. "orl/robot_state".
    pub name: &'static str,
    /// Longest accepted gap between two samples; `None` for aperiodic services.
    pub deadline: Option<Duration>,
    /// Samples a late subscriber receives on connecting.
    pub history: usize,
    /// Samples a subscriber buffers before the oldest is overwritten.
    pub subscriber_buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Samples a recorder's subscriber buffers ([`crate::Ipc::recording_subscriber`]): it
    /// writes to disk and may fall behind longer than a process of the stack would.
    pub record_buffer: usize,
    payload: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    pub const fn new(
        name: &'static str,
        deadline: Option<Duration>,
        history: usize,
        subscriber_buffer: usize,
        max_publishers: usize,
        max_subscribers: usize,
    ) -> Self {
        Self {
            name,
            deadline,
            history,
            subscriber_buffer,
            max_publishers,
            max_subscribers,
            record_buffer: subscriber_buffer,
            payload: PhantomData,
        }
    }

    /// The same topic with a recorder's buffer of `samples`.
    pub const fn with_record_buffer(mut self, samples: usize) -> Self {
        self.record_buffer = samples;
        self
    }

    /// Largest buffer a subscriber of the service may ask for.
    pub fn max_buffer(&self) -> usize {
        self.subscriber_buffer
            .max(self.history)
            .max(self.record_buffer)
            .max(1)
    }
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Topic<T> {}

impl<T> core::fmt::Debug for Topic<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Topic")
            .field("name", &self.name)
            .field("payload", &core::any::type_name::<T>())
            .field("deadline", &self.deadline)
            .finish_non_exhaustive()
    }
}

/// Measured arm state, published by the arm (or simulator) at 1 kHz.
///
/// Every topic has room for one subscriber more than the stack's own, the recorder of
/// `orl run --record`, whose buffer covers a quarter second at the topic's rate.
pub const ROBOT_STATE: Topic<RobotState> = Topic::new(
    "orl/robot_state",
    Some(Duration::from_millis(5)),
    1,
    4,
    1,
    8,
)
.with_record_buffer(256);

/// Arm commands, published by the executive's 1 kHz joint-trajectory executor.
pub const JOINT_COMMAND: Topic<JointCommand> = Topic::new(
    "orl/joint_command",
    Some(Duration::from_millis(5)),
    0,
    4,
    1,
    4,
)
.with_record_buffer(256);

/// Depth frames of the in-hand camera at 30 fps.
pub const DEPTH_FRAME: Topic<DepthFrame> = Topic::new(
    "orl/depth_frame",
    Some(Duration::from_millis(100)),
    1,
    2,
    1,
    4,
)
.with_record_buffer(8);

/// Scene estimates from perception, one per processed frame.
pub const SCENE_ESTIMATE: Topic<SceneEstimate> =
    Topic::new("orl/scene_estimate", None, 1, 4, 1, 5).with_record_buffer(16);

/// Requests to the planner.
pub const PLAN_REQUEST: Topic<PlanRequest> =
    Topic::new("orl/plan_request", None, 1, 4, 2, 3).with_record_buffer(8);

/// Plans from the planner.
pub const PLAN: Topic<Plan> = Topic::new("orl/plan", None, 1, 2, 1, 3).with_record_buffer(4);

/// Executive events.
pub const EXEC_EVENT: Topic<ExecEvent> = Topic::new("orl/exec_event", None, 0, 64, 1, 4);

/// The launcher's heartbeat at 20 Hz; the executive stops the arm when it misses 200 ms.
pub const LAUNCHER_HEARTBEAT: Topic<Heartbeat> = Topic::new(
    "orl/launcher/heartbeat",
    Some(Duration::from_millis(200)),
    1,
    4,
    1,
    8,
)
.with_record_buffer(16);

/// Name and deadline of one service, for listings and monitors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSummary {
    pub name: &'static str,
    pub payload: &'static str,
    pub deadline: Option<Duration>,
}

fn summary<T>(topic: &Topic<T>) -> ServiceSummary {
    ServiceSummary {
        name: topic.name,
        payload: core::any::type_name::<T>(),
        deadline: topic.deadline,
    }
}

/// Every service of the stack.
pub fn all() -> [ServiceSummary; 8] {
    [
        summary(&ROBOT_STATE),
        summary(&JOINT_COMMAND),
        summary(&DEPTH_FRAME),
        summary(&SCENE_ESTIMATE),
        summary(&PLAN_REQUEST),
        summary(&PLAN),
        summary(&EXEC_EVENT),
        summary(&LAUNCHER_HEARTBEAT),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_periodic_services_have_deadlines() {
        let all = all();
        for (i, a) in all.iter().enumerate() {
            assert!(a.name.starts_with("orl/"));
            assert!(all[i + 1..].iter().all(|b| b.name != a.name));
        }
        assert_eq!(ROBOT_STATE.deadline, Some(Duration::from_millis(5)));
        assert_eq!(DEPTH_FRAME.deadline, Some(Duration::from_millis(100)));
        assert_eq!(PLAN.deadline, None);
    }
}
