//! The one way every orl process talks to the others: a node named after the process, stale
//! resources of dead nodes removed at start-up, and typed ports opened from [`Topic`] constants.
//!
//! Each [`Topic`] is a publish-subscribe service plus an event service of the same name; a
//! publisher notifies after each send so subscribers can sleep in a `WaitSet` (with the topic's
//! deadline attached) instead of polling.

use core::fmt::Debug;
use core::time::Duration;

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};

use crate::services::Topic;

/// Anything that can be a topic payload: self-contained, shared-memory safe, buildable in place.
pub trait Payload: ZeroCopySend + PlacementDefault + Debug + 'static {}
impl<T: ZeroCopySend + PlacementDefault + Debug + 'static> Payload for T {}

/// A received sample, read in place from shared memory.
pub type Received<T> = Sample<ipc::Service, T, ()>;
/// A loaned, initialised sample, written in place in shared memory.
pub type Loaned<T> = SampleMut<ipc::Service, T, ()>;

/// How long start-up waits for another process that is already cleaning up a dead node.
const CLEANUP_WAIT: Duration = Duration::from_millis(500);

/// Every failure of this module, naming the process, service and payload concerned.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("{what} {name:?} is not a valid iceoryx2 name: {reason}")]
    InvalidName {
        what: &'static str,
        name: String,
        reason: String,
    },
    #[error("process {process:?} could not create its iceoryx2 node: {reason:?}")]
    CreateNode {
        process: String,
        reason: iceoryx2::node::NodeCreationFailure,
    },
    #[error("listing iceoryx2 nodes failed: {0:?}")]
    ListNodes(iceoryx2::node::NodeListFailure),
    #[error(
        "service {service:?} is in use by a live process with a different payload type than \
         {payload} ({size} bytes): rebuild every process from the same `messages` crate, or \
         stop the process that still runs the old build"
    )]
    IncompatibleTypes {
        service: String,
        payload: &'static str,
        size: usize,
    },
    #[error("opening {pattern} service {service:?} failed: {reason}")]
    OpenService {
        service: String,
        pattern: &'static str,
        reason: String,
    },
    #[error("creating a {port} on service {service:?} failed: {reason}")]
    CreatePort {
        service: String,
        port: &'static str,
        reason: String,
    },
    #[error("{operation} on service {service:?} failed: {reason}")]
    Transfer {
        service: String,
        operation: &'static str,
        reason: String,
    },
    #[error("wait set: {0}")]
    WaitSet(String),
}

/// A node that died without cleaning up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeadNode {
    pub name: String,
    pub pid: Option<i32>,
}

/// What start-up found and removed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose stale resources were removed (by us or by a concurrent cleaner).
    pub removed: Vec<DeadNode>,
    /// Dead nodes that could not be cleaned up, with the reason.
    pub failed: Vec<(DeadNode, String)>,
}

/// Removes the stale shared-memory resources of every dead node under `config`.
pub fn cleanup_dead_nodes(config: &Config) -> Result<CleanupReport, IpcError> {
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::ListNodes)?;

    let mut report = CleanupReport::default();
    for view in dead {
        let node = DeadNode {
            name: view
                .details()
                .as_ref()
                .map(|d| d.name().as_str().to_owned())
                .unwrap_or_default(),
            pid: view.details().as_ref().map(|d| d.process_id().value()),
        };
        match view.blocking_remove_stale_resources(CLEANUP_WAIT) {
            Ok(()) => report.removed.push(node),
            Err(e) => report.failed.push((node, format!("{e:?}"))),
        }
    }
    Ok(report)
}

/// Options of [`Ipc`]; start with [`Ipc::builder`].
#[derive(Debug, Clone)]
pub struct IpcBuilder {
    process: String,
    namespace: String,
    config: Option<Config>,
}

impl IpcBuilder {
    /// Prefix every service name with `namespace/` (tests and parallel simulations use this
    /// to keep their services apart).
    pub fn namespace(mut self, namespace: &str) -> Self {
        self.namespace = namespace.to_owned();
        self
    }

    /// Use this iceoryx2 configuration instead of the global one.
    pub fn config(mut self, config: &Config) -> Self {
        self.config = Some(config.clone());
        self
    }

    /// Cleans up dead nodes, then creates the node.
    pub fn open(self) -> Result<Ipc, IpcError> {
        let config = self
            .config
            .unwrap_or_else(|| Config::global_config().clone());
        let invalid_name = |reason: String| IpcError::InvalidName {
            what: "node name",
            name: self.process.clone(),
            reason,
        };
        if self.process.is_empty() {
            return Err(invalid_name("a process must name its node".into()));
        }
        let name = NodeName::new(&self.process).map_err(|e| invalid_name(format!("{e:?}")))?;
        let cleanup = cleanup_dead_nodes(&config)?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            // The process decides itself how to stop; ports must not swallow SIGINT.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|reason| IpcError::CreateNode {
                process: self.process.clone(),
                reason,
            })?;
        Ok(Ipc {
            node,
            namespace: self.namespace,
            cleanup,
        })
    }
}

/// The service name and the two iceoryx2 services behind a topic.
type OpenedTopic<T> = (
    String,
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
);

/// The iceoryx2 node of one process.
#[derive(Debug)]
pub struct Ipc {
    node: Node<ipc::Service>,
    namespace: String,
    cleanup: CleanupReport,
}

impl Ipc {
    /// Opens the node of `process` with the global configuration and no namespace.
    pub fn open(process: &str) -> Result<Ipc, IpcError> {
        Self::builder(process).open()
    }

    pub fn builder(process: &str) -> IpcBuilder {
        IpcBuilder {
            process: process.to_owned(),
            namespace: String::new(),
            config: None,
        }
    }

    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// What start-up cleaned up.
    pub fn cleanup_report(&self) -> &CleanupReport {
        &self.cleanup
    }

    /// The full service name of `topic` in this node's namespace.
    pub fn service_name<T>(&self, topic: &Topic<T>) -> String {
        if self.namespace.is_empty() {
            topic.name.to_owned()
        } else {
            format!("{}/{}", self.namespace, topic.name)
        }
    }

    fn iox_service_name<T>(&self, topic: &Topic<T>) -> Result<(String, ServiceName), IpcError> {
        let name = self.service_name(topic);
        let iox = ServiceName::new(&name).map_err(|e| IpcError::InvalidName {
            what: "service name",
            name: name.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok((name, iox))
    }

    fn open_pubsub<T: Payload>(&self, topic: &Topic<T>) -> Result<OpenedTopic<T>, IpcError> {
        let (name, iox) = self.iox_service_name(topic)?;
        let open = || {
            self.node
                .service_builder(&iox)
                .publish_subscribe::<T>()
                .history_size(topic.history)
                .subscriber_max_buffer_size(topic.max_buffer())
                .max_publishers(topic.max_publishers)
                .max_subscribers(topic.max_subscribers)
                .enable_safe_overflow(true)
                .open_or_create()
        };
        let incompatible = |e: &PublishSubscribeOpenOrCreateError| {
            matches!(
                e,
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes
                )
            )
        };
        let pubsub = match open() {
            Ok(f) => f,
            // The other user may have died since start-up: clean up once more and retry.
            Err(e) if incompatible(&e) => {
                cleanup_dead_nodes(self.node.config())?;
                open().map_err(|e| {
                    if incompatible(&e) {
                        IpcError::IncompatibleTypes {
                            service: name.clone(),
                            payload: core::any::type_name::<T>(),
                            size: core::mem::size_of::<T>(),
                        }
                    } else {
                        IpcError::OpenService {
                            service: name.clone(),
                            pattern: "publish-subscribe",
                            reason: format!("{e:?}"),
                        }
                    }
                })?
            }
            Err(e) => {
                return Err(IpcError::OpenService {
                    service: name,
                    pattern: "publish-subscribe",
                    reason: format!("{e:?}"),
                });
            }
        };
        let event = self
            .node
            .service_builder(&iox)
            .event()
            .open_or_create()
            .map_err(|e| IpcError::OpenService {
                service: name.clone(),
                pattern: "event",
                reason: format!("{e:?}"),
            })?;
        Ok((name, pubsub, event))
    }

    /// A publisher of `topic` that wakes the topic's subscribers after every send.
    pub fn publisher<T: Payload>(&self, topic: &Topic<T>) -> Result<TopicPublisher<T>, IpcError> {
        let (service, pubsub, event) = self.open_pubsub(topic)?;
        let port_error = |port, e: &dyn Debug| IpcError::CreatePort {
            service: service.clone(),
            port,
            reason: format!("{e:?}"),
        };
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(|e| port_error("publisher", &e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| port_error("notifier", &e))?;
        Ok(TopicPublisher {
            service,
            publisher,
            notifier,
        })
    }

    /// A subscriber of `topic` with the topic's buffer, history and deadline.
    pub fn subscriber<T: Payload>(&self, topic: &Topic<T>) -> Result<TopicSubscriber<T>, IpcError> {
        self.subscriber_with_buffer(topic, topic.subscriber_buffer)
    }

    /// A subscriber of `topic` with the recorder's buffer ([`Topic::record_buffer`]).
    pub fn recording_subscriber<T: Payload>(
        &self,
        topic: &Topic<T>,
    ) -> Result<TopicSubscriber<T>, IpcError> {
        self.subscriber_with_buffer(topic, topic.record_buffer)
    }

    fn subscriber_with_buffer<T: Payload>(
        &self,
        topic: &Topic<T>,
        buffer: usize,
    ) -> Result<TopicSubscriber<T>, IpcError> {
        let (service, pubsub, event) = self.open_pubsub(topic)?;
        let port_error = |port, e: &dyn Debug| IpcError::CreatePort {
            service: service.clone(),
            port,
            reason: format!("{e:?}"),
        };
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(buffer.max(topic.history).max(1))
            .history_request(topic.history)
            .create()
            .map_err(|e| port_error("subscriber", &e))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| port_error("listener", &e))?;
        Ok(TopicSubscriber {
            service,
            deadline: topic.deadline,
            subscriber,
            listener,
        })
    }
}

/// Publishing end of a topic.
#[derive(Debug)]
pub struct TopicPublisher<T: Payload> {
    service: String,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Payload> TopicPublisher<T> {
    pub fn service(&self) -> &str {
        &self.service
    }

    fn transfer_error(&self, operation: &'static str, e: impl Debug) -> IpcError {
        IpcError::Transfer {
            service: self.service.clone(),
            operation,
            reason: format!("{e:?}"),
        }
    }

    /// Loans a sample in shared memory, initialised in place to `T`'s default.
    pub fn loan(&self) -> Result<Loaned<T>, IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| self.transfer_error("loan", e))?;
        // SAFETY: the loaned chunk is valid and aligned for `T`; `placement_default`
        // initialises every field, so the sample may be treated as initialised.
        unsafe {
            T::placement_default(sample.payload_mut().as_mut_ptr());
            Ok(sample.assume_init())
        }
    }

    /// Sends a loaned sample and wakes the subscribers; returns how many received it.
    pub fn send(&self, sample: Loaned<T>) -> Result<usize, IpcError> {
        let n = sample.send().map_err(|e| self.transfer_error("send", e))?;
        self.notify()?;
        Ok(n)
    }

    /// Loans a sample, lets `fill` write it in place, sends it.
    pub fn publish_with(&self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let mut sample = self.loan()?;
        fill(sample.payload_mut());
        self.send(sample)
    }

    /// Connects subscribers that appeared since the last send, so that a history sample
    /// reaches a late subscriber without waiting for the next publication.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher
            .update_connections()
            .map_err(|e| self.transfer_error("update_connections", e))
    }

    /// Sends a copy of a small value.
    pub fn send_copy(&self, value: T) -> Result<usize, IpcError> {
        let n = self
            .publisher
            .send_copy(value)
            .map_err(|e| self.transfer_error("send", e))?;
        self.notify()?;
        Ok(n)
    }

    fn notify(&self) -> Result<(), IpcError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| self.transfer_error("notify", e))
    }
}

/// Receiving end of a topic.
#[derive(Debug)]
pub struct TopicSubscriber<T: Payload> {
    service: String,
    deadline: Option<Duration>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
}

impl<T: Payload> TopicSubscriber<T> {
    pub fn service(&self) -> &str {
        &self.service
    }

    /// The topic's deadline.
    pub fn deadline(&self) -> Option<Duration> {
        self.deadline
    }

    /// The listener that publishers of this topic notify; attach it to a `WaitSet`.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Attaches the listener to `waitset`, with the topic's deadline when it has one.
    pub fn attach<'w, 'a>(
        &'a self,
        waitset: &'w WaitSet<ipc::Service>,
    ) -> Result<WaitSetGuard<'w, 'a, ipc::Service>, IpcError> {
        match self.deadline {
            Some(d) => waitset.attach_deadline(&self.listener, d),
            None => waitset.attach_notification(&self.listener),
        }
        .map_err(|e| IpcError::WaitSet(format!("attaching {:?}: {e:?}", self.service)))
    }

    /// Consumes pending wake-ups (call after the wait set reported this listener).
    pub fn drain_notifications(&self) -> Result<u64, IpcError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| self.transfer_error("drain notifications", e))
    }

    fn transfer_error(&self, operation: &'static str, e: impl Debug) -> IpcError {
        IpcError::Transfer {
            service: self.service.clone(),
            operation,
            reason: format!("{e:?}"),
        }
    }

    /// The oldest unread sample, if any.
    pub fn receive(&self) -> Result<Option<Received<T>>, IpcError> {
        self.subscriber
            .receive()
            .map_err(|e| self.transfer_error("receive", e))
    }

    /// The newest unread sample, dropping older ones.
    pub fn latest(&self) -> Result<Option<Received<T>>, IpcError> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    /// Waits up to `timeout` for a sample, sleeping on the listener.
    pub fn wait_for_sample(&self, timeout: Duration) -> Result<Option<Received<T>>, IpcError> {
        let start = std::time::Instant::now();
        loop {
            if let Some(s) = self.receive()? {
                return Ok(Some(s));
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            match self.listener.timed_wait(|_| {}, left) {
                Ok(_) => {}
                // A signal (SIGTERM, SIGINT) woke the wait: hand control back so the caller
                // can look at its stop flag instead of failing on a clean shutdown.
                Err(ListenerWaitError::InterruptSignal) => return self.receive(),
                Err(e) => return Err(self.transfer_error("wait", e)),
            }
        }
    }
}

/// The wait set type of orl processes.
pub type IpcWaitSet = WaitSet<ipc::Service>;
pub use iceoryx2::prelude::{CallbackProgression, WaitSetAttachmentId, WaitSetGuard};

/// A wait set for subscriber listeners and intervals; signals are left to the process.
pub fn waitset() -> Result<IpcWaitSet, IpcError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::WaitSet(format!("creating: {e:?}")))
}
