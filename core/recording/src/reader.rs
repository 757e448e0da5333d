//! [`RecordingFile`]: a recording read back, its raw payloads checked against this build's
//! layouts before any is decoded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use orl_messages::layout::boxed_from_bytes;
use orl_messages::{LayoutError, PayloadLayout};

use crate::recorded::{RAW_ENCODING, RAW_SCHEMA_ENCODING, Recorded};

/// Why a recording cannot be read (every variant names the file).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: cannot read the recording: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a readable MCAP file: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("{path}: no channel {topic:?} (the file has: {present})")]
    NoChannel {
        path: PathBuf,
        topic: String,
        present: String,
    },
    #[error(
        "{path}: channel {topic:?} holds {recorded}, where this build's payload is {expected}: \
         it was recorded by another build of orl-messages; replay it with that build"
    )]
    Layout {
        path: PathBuf,
        topic: String,
        recorded: String,
        expected: PayloadLayout,
    },
    #[error("{path}: message {index} of {topic:?}: {source}")]
    Payload {
        path: PathBuf,
        topic: String,
        index: usize,
        source: LayoutError,
    },
    #[error("{path}: message {index} of {topic:?} is not JSON: {source}")]
    Json {
        path: PathBuf,
        topic: String,
        index: usize,
        source: serde_json::Error,
    },
}

/// One channel of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema: Vec<u8>,
    pub messages: u64,
}

/// A channel's schema: name, encoding, data.
type SchemaRecord = (String, String, Vec<u8>);

/// One raw message: its times and payload bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    pub log_ns: u64,
    pub publish_ns: u64,
    pub bytes: Vec<u8>,
}

/// A recording in memory.
pub struct RecordingFile {
    path: PathBuf,
    data: Vec<u8>,
}

impl RecordingFile {
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let data = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_owned(),
            source,
        })?;
        let file = Self {
            path: path.to_owned(),
            data,
        };
        // Fail on a file that is not MCAP now, not at the first query.
        if !file.data.starts_with(mcap::MAGIC) {
            return Err(file.mcap(mcap::McapError::BadMagic));
        }
        Ok(file)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap(&self, source: mcap::McapError) -> ReadError {
        ReadError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Every channel with its message count, in the order of first appearance.
    pub fn channels(&self) -> Result<Vec<ChannelInfo>, ReadError> {
        let mut out: Vec<ChannelInfo> = Vec::new();
        let mut index: BTreeMap<u16, usize> = BTreeMap::new();
        for m in mcap::MessageStream::new(&self.data).map_err(|e| self.mcap(e))? {
            let m = m.map_err(|e| self.mcap(e))?;
            let at = *index.entry(m.channel.id).or_insert_with(|| {
                let schema = m.channel.schema.as_deref();
                out.push(ChannelInfo {
                    topic: m.channel.topic.clone(),
                    message_encoding: m.channel.message_encoding.clone(),
                    schema_name: schema.map_or_else(String::new, |s| s.name.clone()),
                    schema_encoding: schema.map_or_else(String::new, |s| s.encoding.clone()),
                    schema: schema.map_or_else(Vec::new, |s| s.data.to_vec()),
                    messages: 0,
                });
                out.len() - 1
            });
            out[at].messages += 1;
        }
        Ok(out)
    }

    /// The metadata record `name`, if the file has one.
    pub fn metadata(&self, name: &str) -> Result<Option<BTreeMap<String, String>>, ReadError> {
        for record in mcap::read::LinearReader::new(&self.data).map_err(|e| self.mcap(e))? {
            if let mcap::records::Record::Metadata(m) = record.map_err(|e| self.mcap(e))?
                && m.name == name
            {
                return Ok(Some(m.metadata));
            }
        }
        Ok(None)
    }

    /// The attachment `name`, if the file has one.
    pub fn attachment(&self, name: &str) -> Result<Option<Vec<u8>>, ReadError> {
        for record in mcap::read::LinearReader::new(&self.data).map_err(|e| self.mcap(e))? {
            if let mcap::records::Record::Attachment { header, data, .. } =
                record.map_err(|e| self.mcap(e))?
                && header.name == name
            {
                return Ok(Some(data.into_owned()));
            }
        }
        Ok(None)
    }

    /// The messages of `topic` as they are stored, with the channel's schema.
    fn messages_of(
        &self,
        topic: &str,
    ) -> Result<(Option<SchemaRecord>, String, Vec<RawMessage>), ReadError> {
        let mut schema = None;
        let mut encoding = None;
        let mut out = Vec::new();
        let mut present = std::collections::BTreeSet::new();
        for m in mcap::MessageStream::new(&self.data).map_err(|e| self.mcap(e))? {
            let m = m.map_err(|e| self.mcap(e))?;
            if m.channel.topic != topic {
                present.insert(m.channel.topic.clone());
                continue;
            }
            if encoding.is_none() {
                encoding = Some(m.channel.message_encoding.clone());
                schema = m
                    .channel
                    .schema
                    .as_deref()
                    .map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec()));
            }
            out.push(RawMessage {
                log_ns: m.log_time,
                publish_ns: m.publish_time,
                bytes: m.data.into_owned(),
            });
        }
        let Some(encoding) = encoding else {
            return Err(ReadError::NoChannel {
                path: self.path.clone(),
                topic: topic.to_owned(),
                present: present.into_iter().collect::<Vec<_>>().join(", "),
            });
        };
        Ok((schema, encoding, out))
    }

    /// The raw payloads of `T`'s topic, once its channel's layout is this build's.
    pub fn raw<T: Recorded>(&self) -> Result<Vec<RawMessage>, ReadError> {
        let topic = T::TOPIC.name;
        let (schema, encoding, messages) = self.messages_of(topic)?;
        let expected = PayloadLayout::of::<T>();
        let recorded = describe_layout(&encoding, schema.as_ref());
        let layout_matches = encoding == RAW_ENCODING
            && schema
                .as_ref()
                .is_some_and(|(name, schema_encoding, data)| {
                    schema_encoding == RAW_SCHEMA_ENCODING
                        && *name == expected.type_name
                        && serde_json::from_slice::<serde_json::Value>(data).is_ok_and(|v| {
                            v["type"] == expected.type_name.as_str()
                                && v["size"] == expected.size
                                && v["align"] == expected.align
                                && v["layout_version"] == expected.version
                        })
                });
        if !layout_matches {
            return Err(ReadError::Layout {
                path: self.path.clone(),
                topic: topic.to_owned(),
                recorded,
                expected,
            });
        }
        Ok(messages)
    }

    /// The payloads of `T`'s topic with their log times, checked and decoded.
    pub fn decoded<T: Recorded>(&self) -> Result<Vec<(u64, Box<T>)>, ReadError> {
        self.raw::<T>()?
            .into_iter()
            .enumerate()
            .map(|(index, m)| {
                boxed_from_bytes::<T>(&m.bytes)
                    .map(|v| (m.log_ns, v))
                    .map_err(|source| ReadError::Payload {
                        path: self.path.clone(),
                        topic: T::TOPIC.name.to_owned(),
                        index,
                        source,
                    })
            })
            .collect()
    }

    /// The JSON messages of a viewer channel, parsed.
    pub fn json(&self, topic: &str) -> Result<Vec<(u64, serde_json::Value)>, ReadError> {
        let (_, _, messages) = self.messages_of(topic)?;
        messages
            .into_iter()
            .enumerate()
            .map(|(index, m)| {
                serde_json::from_slice(&m.bytes)
                    .map(|v| (m.log_ns, v))
                    .map_err(|source| ReadError::Json {
                        path: self.path.clone(),
                        topic: topic.to_owned(),
                        index,
                        source,
                    })
            })
            .collect()
    }
}

/// The layout a channel says it holds, for the error message.
fn describe_layout(encoding: &str, schema: Option<&SchemaRecord>) -> String {
    match schema {
        None => format!("messages of encoding {encoding:?} without a schema"),
        Some((name, schema_encoding, data)) if schema_encoding == RAW_SCHEMA_ENCODING => {
            match serde_json::from_slice::<serde_json::Value>(data) {
                Ok(v) => format!(
                    "{name} ({} bytes, align {}, layout version {})",
                    v["size"], v["align"], v["layout_version"]
                ),
                Err(_) => format!("{name} with an unreadable layout schema"),
            }
        }
        Some((name, schema_encoding, _)) => {
            format!("{name} (schema encoding {schema_encoding:?}, message encoding {encoding:?})")
        }
    }
}
