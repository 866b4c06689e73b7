//! Reading recordings back, whole or cut short by a crash.

use crate::writer::{METADATA_NAME, REALTIME_MINUS_MONOTONIC_KEY};
use mcap::read::{LinearReader, MessageStream, Options};
use mcap::records::Record;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What went wrong reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not an MCAP file: {reason}")]
    NotMcap { path: PathBuf, reason: String },
    #[error("{path} has no `auv` metadata record with `{key}`: not written by auv-recorder?")]
    NoClock { path: PathBuf, key: &'static str },
}

/// One recorded message.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    pub topic: String,
    pub schema_name: String,
    pub sequence: u32,
    /// When it was published on the bus (CLOCK_REALTIME ns).
    pub log_time_ns: u64,
    /// Its JSON form.
    pub data: Vec<u8>,
}

/// A recording file, read into memory.
pub struct Recording {
    path: PathBuf,
    bytes: Vec<u8>,
}

/// Every message of a file, and where it ended.
#[derive(Debug)]
pub struct Contents {
    pub messages: Vec<RecordedMessage>,
    /// `Some(reason)` when the file ends before its footer (a recorder that was killed): the
    /// messages are those of its whole chunks.
    pub truncated: Option<String>,
}

impl Contents {
    /// The last heartbeat of `service` in the recording (its counters as it last reported).
    pub fn last_health(&self, service: &str) -> Option<ipc_types::Health> {
        self.messages
            .iter()
            .rev()
            .filter(|m| m.topic == "health")
            .filter_map(|m| ipc_types::json::from_json::<ipc_types::Health>(&m.data).ok())
            .find(|h| h.service.as_str() == service)
    }
}

impl Recording {
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_owned(),
            source,
        })?;
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(ReadError::NotMcap {
                path: path.to_owned(),
                reason: "it does not start with the MCAP magic".into(),
            });
        }
        Ok(Self {
            path: path.to_owned(),
            bytes,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// True when the file ends with the MCAP magic (it was closed by its writer).
    pub fn is_complete(&self) -> bool {
        self.bytes.len() >= 2 * mcap::MAGIC.len() && self.bytes.ends_with(mcap::MAGIC)
    }

    /// The `auv` metadata record: the domain, the recorder's start and its clock offset.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let Ok(reader) =
            LinearReader::new_with_options(&self.bytes, Options::IgnoreEndMagic.into())
        else {
            return BTreeMap::new();
        };
        for record in reader {
            match record {
                Ok(Record::Metadata(metadata)) if metadata.name == METADATA_NAME => {
                    return metadata.metadata;
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        BTreeMap::new()
    }

    /// `CLOCK_REALTIME - CLOCK_MONOTONIC` (ns) while it was recorded.
    pub fn realtime_minus_monotonic_ns(&self) -> Result<i64, ReadError> {
        self.metadata()
            .get(REALTIME_MINUS_MONOTONIC_KEY)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| ReadError::NoClock {
                path: self.path.clone(),
                key: REALTIME_MINUS_MONOTONIC_KEY,
            })
    }

    /// Every message in file order, reading past neither a torn chunk nor a missing footer.
    pub fn contents(&self) -> Result<Contents, ReadError> {
        let stream = MessageStream::new_with_options(&self.bytes, Options::IgnoreEndMagic.into())
            .map_err(|e| ReadError::NotMcap {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        let mut messages = Vec::new();
        let mut truncated = None;
        for message in stream {
            match message {
                Ok(message) => messages.push(RecordedMessage {
                    topic: message.channel.topic.clone(),
                    schema_name: message
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    sequence: message.sequence,
                    log_time_ns: message.log_time,
                    data: message.data.into_owned(),
                }),
                Err(error) => {
                    truncated = Some(error.to_string());
                    break;
                }
            }
        }
        if truncated.is_none() && !self.is_complete() {
            truncated = Some("the file ends without its footer".into());
        }
        Ok(Contents {
            messages,
            truncated,
        })
    }
}
