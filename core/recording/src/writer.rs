//! [`Recorder`]: a subscriber of every topic in one namespace, and the MCAP file it writes.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use orl_messages::clock::monotonic_ns;
use orl_messages::layout::shared_bytes;
use orl_messages::{
    DepthFrame, ExecEvent, Heartbeat, Ipc, IpcError, JointCommand, Plan, PlanRequest, RobotState,
    SceneEstimate, TopicSubscriber,
};

use crate::foxglove::{FOXGLOVE_CHANNELS, FoxgloveOut};
use crate::queue::{ByteQueue, Captured};
use crate::recorded::{RAW_ENCODING, RAW_SCHEMA_ENCODING, Recorded, TOPICS, topic_index};

/// How often the subscriber thread drains its subscribers: well inside the smallest record
/// buffer's span (256 samples of the 1 kHz topics).
const DRAIN_PERIOD: Duration = Duration::from_millis(2);
/// Nice value of the writer thread: batch work beside the 1 kHz loops, as perception's.
const WRITER_NICE: i32 = 10;

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: cannot create the recording: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: writing MCAP: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("recorder's subscribers: {0}")]
    Ipc(#[from] IpcError),
    #[error("recorder thread: {0}")]
    Thread(String),
}

/// A file stored in the recording beside the messages (the scenario, the process graph).
#[derive(Debug, Clone)]
pub struct Attachment {
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// What the recording says about its run: named string maps (MCAP metadata) and attachments.
#[derive(Debug, Clone, Default)]
pub struct RunInfo {
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub attachments: Vec<Attachment>,
}

/// Counts of one topic.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicTally {
    pub topic: &'static str,
    /// Samples written to the file.
    pub recorded: u64,
    /// Samples received but dropped because the writer's queue was full (disk too slow).
    pub dropped: u64,
    /// Publication counters skipped between received samples: samples the recorder never
    /// received (its subscriber buffer overflowed) or that the publisher never sent.
    pub sequence_gaps: u64,
}

/// What a finished recording holds.
#[derive(Debug, Clone)]
pub struct RecordingSummary {
    pub path: PathBuf,
    /// In `TOPICS` order.
    pub topics: Vec<TopicTally>,
    pub foxglove_messages: u64,
    /// Payloads whose viewer messages could not be made (bytes not of this build's layout).
    pub unconvertible: u64,
    pub file_bytes: u64,
    /// Between the first and last log time, s.
    pub span_s: f64,
}

impl RecordingSummary {
    pub fn dropped(&self) -> u64 {
        self.topics.iter().map(|t| t.dropped).sum()
    }

    /// One line per topic and a total, for the end of a run.
    pub fn report(&self) -> String {
        let mut out = format!(
            "recorded {} ({:.1} MB, {:.1} s, {:.2} MB/s):",
            self.path.display(),
            self.file_bytes as f64 / 1e6,
            self.span_s,
            self.file_bytes as f64 / 1e6 / self.span_s.max(1e-9)
        );
        for t in &self.topics {
            out += &format!(
                "\n  {:<24} {:>7} recorded, {} dropped (queue full), {} sequence gap(s)",
                t.topic, t.recorded, t.dropped, t.sequence_gaps
            );
        }
        out += &format!(
            "\n  {} viewer message(s) beside them{}",
            self.foxglove_messages,
            if self.unconvertible > 0 {
                format!(", {} payload(s) not convertible", self.unconvertible)
            } else {
                String::new()
            }
        );
        out
    }
}

/// Records every topic of one namespace until [`Recorder::finish`].
pub struct Recorder {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    queue: Arc<ByteQueue>,
    subscriber: Option<JoinHandle<Result<Vec<TopicTally>, RecordingError>>>,
    writer: Option<JoinHandle<Result<WriterTally, RecordingError>>>,
}

#[derive(Debug, Default)]
struct WriterTally {
    written: Vec<u64>,
    foxglove: u64,
    unconvertible: u64,
    first_ns: Option<u64>,
    last_ns: u64,
}

type McapWriter = mcap::Writer<BufWriter<File>>;

impl Recorder {
    /// Creates `path`, writes `info` and the channels, and subscribes to every topic of
    /// `namespace`; returns once the subscribers exist, so that nothing published after it
    /// is missed. The writer's queue holds at most `queue_bytes` of payloads.
    pub fn start(
        path: &Path,
        namespace: &str,
        info: &RunInfo,
        queue_bytes: usize,
    ) -> Result<Self, RecordingError> {
        let mcap_error = |source| RecordingError::Mcap {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(|source| RecordingError::Create {
            path: path.to_owned(),
            source,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Level 1: depth frames are most of the bytes, and the machine has two cores.
            .compression_level(1)
            .library(concat!("orl-recording ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_error)?;
        let mut raw_channels = Vec::new();
        for topic in &TOPICS {
            let layout = (topic.layout)();
            let schema = serde_json::json!({
                "type": layout.type_name,
                "size": layout.size,
                "align": layout.align,
                "layout_version": layout.version,
            });
            let schema_id = writer
                .add_schema(
                    &layout.type_name,
                    RAW_SCHEMA_ENCODING,
                    schema.to_string().as_bytes(),
                )
                .map_err(mcap_error)?;
            let metadata = BTreeMap::from([
                ("size".to_owned(), layout.size.to_string()),
                ("align".to_owned(), layout.align.to_string()),
                ("layout_version".to_owned(), layout.version.to_string()),
            ]);
            raw_channels.push(
                writer
                    .add_channel(schema_id, topic.name, RAW_ENCODING, &metadata)
                    .map_err(mcap_error)?,
            );
        }
        let mut foxglove_channels = Vec::new();
        for channel in &FOXGLOVE_CHANNELS {
            let schema_id = writer
                .add_schema(channel.schema_name, "jsonschema", channel.schema.as_bytes())
                .map_err(mcap_error)?;
            foxglove_channels.push(
                writer
                    .add_channel(schema_id, channel.topic, "json", &BTreeMap::new())
                    .map_err(mcap_error)?,
            );
        }
        let now = monotonic_ns();
        for (name, metadata) in &info.metadata {
            writer
                .write_metadata(&mcap::records::Metadata {
                    name: name.clone(),
                    metadata: metadata.clone(),
                })
                .map_err(mcap_error)?;
        }
        for a in &info.attachments {
            writer
                .attach(&mcap::Attachment {
                    log_time: now,
                    create_time: now,
                    name: a.name.clone(),
                    media_type: a.media_type.clone(),
                    data: Cow::Borrowed(&a.data),
                })
                .map_err(mcap_error)?;
        }

        let stop = Arc::new(AtomicBool::new(false));
        let queue = Arc::new(ByteQueue::new(queue_bytes));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let subscriber = {
            let (stop, queue, namespace) =
                (Arc::clone(&stop), Arc::clone(&queue), namespace.to_owned());
            std::thread::Builder::new()
                .name("recorder-subscriber".into())
                .spawn(move || subscribe(&namespace, &stop, &queue, ready_tx))
                .map_err(|e| RecordingError::Thread(e.to_string()))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = subscriber.join();
                return Err(e.into());
            }
            Err(_) => {
                let e = join_error(subscriber.join().err());
                return Err(RecordingError::Thread(e));
            }
        }
        let writer = {
            let (queue, path) = (Arc::clone(&queue), path.to_owned());
            std::thread::Builder::new()
                .name("recorder-writer".into())
                .spawn(move || {
                    lower_priority();
                    write(&mut writer, &queue, &raw_channels, &foxglove_channels)
                        .and_then(|tally| {
                            writer.finish()?;
                            Ok(tally)
                        })
                        .map_err(|source| RecordingError::Mcap { path, source })
                })
                .map_err(|e| RecordingError::Thread(e.to_string()))?
        };
        Ok(Self {
            path: path.to_owned(),
            stop,
            queue,
            subscriber: Some(subscriber),
            writer: Some(writer),
        })
    }

    /// Stops subscribing, writes what is queued, closes the file and says what it holds.
    pub fn finish(mut self) -> Result<RecordingSummary, RecordingError> {
        self.stop.store(true, Ordering::Relaxed);
        let subscribed = self.subscriber.take().map(JoinHandle::join);
        self.queue.close();
        let written = self.writer.take().map(JoinHandle::join);
        let mut topics = match subscribed {
            Some(Ok(r)) => r?,
            Some(Err(e)) => return Err(RecordingError::Thread(join_error(Some(e)))),
            None => return Err(RecordingError::Thread("already finished".into())),
        };
        let tally = match written {
            Some(Ok(r)) => r?,
            Some(Err(e)) => return Err(RecordingError::Thread(join_error(Some(e)))),
            None => return Err(RecordingError::Thread("already finished".into())),
        };
        for (t, &n) in topics.iter_mut().zip(&tally.written) {
            t.recorded = n;
        }
        let file_bytes = std::fs::metadata(&self.path)
            .map(|m| m.len())
            .map_err(|source| RecordingError::Create {
                path: self.path.clone(),
                source,
            })?;
        Ok(RecordingSummary {
            path: self.path.clone(),
            topics,
            foxglove_messages: tally.foxglove,
            unconvertible: tally.unconvertible,
            file_bytes,
            span_s: tally.first_ns.map_or(0.0, |first| {
                tally.last_ns.saturating_sub(first) as f64 * 1e-9
            }),
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Not finished (an error path of the caller): stop the threads, keep what was written.
        self.stop.store(true, Ordering::Relaxed);
        if let Some(s) = self.subscriber.take() {
            let _ = s.join();
        }
        self.queue.close();
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

fn join_error(e: Option<Box<dyn std::any::Any + Send>>) -> String {
    e.and_then(|p| {
        p.downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
    })
    .unwrap_or_else(|| "a recorder thread ended without an answer".into())
}

/// Lowers this thread's priority; a refusal leaves it where it was.
fn lower_priority() {
    // SAFETY: gettid(2) and setpriority(2) on this thread only; both take plain integers.
    let rc = unsafe {
        let tid = libc::gettid();
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, WRITER_NICE)
    };
    if rc != 0 {
        tracing::debug!("recorder writer keeps its priority (setpriority refused)");
    }
}

/// A subscriber of one topic, drained into the queue.
trait Port {
    fn drain(&mut self, queue: &ByteQueue, tally: &mut TopicTally) -> Result<(), IpcError>;
}

struct TypedPort<T: Recorded> {
    subscriber: TopicSubscriber<T>,
    topic: usize,
    last_sequence: Option<u64>,
}

impl<T: Recorded> Port for TypedPort<T> {
    fn drain(&mut self, queue: &ByteQueue, tally: &mut TopicTally) -> Result<(), IpcError> {
        while let Some(sample) = self.subscriber.receive()? {
            let receive_ns = monotonic_ns();
            let value: &T = sample.payload();
            if let Some(seq) = value.publication_sequence() {
                // A counter that goes back is a restarted publisher, not a loss.
                if let Some(last) = self.last_sequence
                    && seq > last + 1
                {
                    tally.sequence_gaps += seq - last - 1;
                }
                self.last_sequence = Some(seq);
            }
            // SAFETY: `value` lies in the subscriber's shared-memory sample.
            let bytes = unsafe { shared_bytes(value) }.to_vec();
            let item = Captured {
                topic: self.topic,
                log_ns: value.stamp_ns().unwrap_or(receive_ns),
                receive_ns,
                bytes,
            };
            if queue.try_push(item).is_err() {
                tally.dropped += 1;
            }
        }
        Ok(())
    }
}

fn port<T: Recorded>(ipc: &Ipc) -> Result<Box<dyn Port>, IpcError> {
    Ok(Box::new(TypedPort::<T> {
        subscriber: ipc.recording_subscriber(&T::TOPIC)?,
        topic: topic_index::<T>(),
        last_sequence: None,
    }))
}

fn subscribe(
    namespace: &str,
    stop: &AtomicBool,
    queue: &ByteQueue,
    ready: std::sync::mpsc::Sender<Result<(), IpcError>>,
) -> Result<Vec<TopicTally>, RecordingError> {
    let opened = (|| -> Result<(Ipc, Vec<Box<dyn Port>>), IpcError> {
        let ipc = Ipc::builder("orl-recorder").namespace(namespace).open()?;
        let ports = vec![
            port::<RobotState>(&ipc)?,
            port::<JointCommand>(&ipc)?,
            port::<DepthFrame>(&ipc)?,
            port::<SceneEstimate>(&ipc)?,
            port::<PlanRequest>(&ipc)?,
            port::<Plan>(&ipc)?,
            port::<ExecEvent>(&ipc)?,
            port::<Heartbeat>(&ipc)?,
        ];
        Ok((ipc, ports))
    })();
    let (_ipc, mut ports) = match opened {
        Ok(o) => {
            let _ = ready.send(Ok(()));
            o
        }
        Err(e) => {
            let text = e.to_string();
            let _ = ready.send(Err(e));
            return Err(RecordingError::Thread(text));
        }
    };
    let mut tallies: Vec<TopicTally> = TOPICS
        .iter()
        .map(|t| TopicTally {
            topic: t.name,
            ..TopicTally::default()
        })
        .collect();
    loop {
        // Read before draining: the sweep after the stop takes what came before it.
        let stopping = stop.load(Ordering::Relaxed);
        for (port, tally) in ports.iter_mut().zip(&mut tallies) {
            port.drain(queue, tally)?;
        }
        if stopping {
            return Ok(tallies);
        }
        std::thread::sleep(DRAIN_PERIOD);
    }
}

fn write(
    writer: &mut McapWriter,
    queue: &ByteQueue,
    raw_channels: &[u16],
    foxglove_channels: &[u16],
) -> Result<WriterTally, mcap::McapError> {
    let mut tally = WriterTally {
        written: vec![0; TOPICS.len()],
        ..WriterTally::default()
    };
    let mut sequences = vec![0u32; raw_channels.len() + foxglove_channels.len()];
    let mut out = FoxgloveOut::default();
    while let Some(item) = queue.pop() {
        let header = |channel_id: u16, sequence: &mut u32| {
            *sequence = sequence.wrapping_add(1);
            mcap::records::MessageHeader {
                channel_id,
                sequence: *sequence,
                log_time: item.log_ns,
                publish_time: item.receive_ns,
            }
        };
        writer.write_to_known_channel(
            &header(raw_channels[item.topic], &mut sequences[item.topic]),
            &item.bytes,
        )?;
        tally.written[item.topic] += 1;
        tally.first_ns = Some(tally.first_ns.map_or(item.log_ns, |f| f.min(item.log_ns)));
        tally.last_ns = tally.last_ns.max(item.log_ns);
        out.messages.clear();
        if (TOPICS[item.topic].foxglove)(&item.bytes, item.log_ns, &mut out).is_err() {
            tally.unconvertible += 1;
            continue;
        }
        for (channel, json) in &out.messages {
            let index = raw_channels.len() + channel;
            writer.write_to_known_channel(
                &header(foxglove_channels[*channel], &mut sequences[index]),
                json,
            )?;
            tally.foxglove += 1;
        }
    }
    Ok(tally)
}
