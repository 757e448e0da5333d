//! Recorded runs: every topic of the stack (`orl_messages::services`) written to an MCAP file
//! while a run lasts, and read back for replay and inspection.
//!
//! Each topic is recorded twice: its `#[repr(C)]` payload bytes on a channel named after the
//! service, with a schema that names the Rust type, its size, alignment and layout version (a
//! file of another layout is refused when read back), and, where a viewer can show it, a JSON
//! message with its JSON Schema in Foxglove's well-known schemas (depth images, the scene
//! estimate's shapes and hulls, frames) or small schemas of ours (joint positions, plans).
//!
//! The [`Recorder`] subscribes like any process of the stack and never blocks a publisher: a
//! thread drains its subscribers into a queue bounded in bytes, a second thread (at nice 10)
//! converts and writes; what does not fit the queue is dropped and counted per topic, and the
//! summary says so. This crate must never depend on another orl crate than `orl-messages`:
//! the command line, tests and tools read recordings without the stack's algorithms.

mod foxglove;
mod queue;
mod reader;
mod recorded;
mod writer;

pub use foxglove::{FOXGLOVE_CHANNELS, FoxgloveChannel};
pub use reader::{ChannelInfo, RawMessage, ReadError, RecordingFile};
pub use recorded::{RAW_ENCODING, RAW_SCHEMA_ENCODING, Recorded, TOPICS, TopicInfo};
pub use writer::{Attachment, Recorder, RecordingError, RecordingSummary, RunInfo, TopicTally};
