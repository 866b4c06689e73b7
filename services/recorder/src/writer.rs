//! MCAP files of bus messages: one channel per topic, JSON messages with a JSON Schema per
//! message type, LZ4-compressed chunks, rotation by size or time.
//!
//! Crash safety. Each file starts with the MCAP header, an `auv` metadata record (the domain
//! and the clock offset) and a first chunk holding every schema and channel. Messages gather in
//! a chunk in memory (`disable_seeking`: nothing of an unfinished chunk is ever in the file);
//! [`McapLog::flush`] compresses the chunk and writes it whole, with its message index, to the
//! file. The recorder flushes every `--flush-ms` (1 s by default), so a SIGKILL loses at most
//! that last second, and what is in the file is a valid MCAP data section that ends early: no
//! data-end record, no summary, no footer. [`crate::reader`] (so `auv replay`), `mcap recover`
//! and Foxglove read such a file up to its last whole chunk.

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// What went wrong writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing {path}: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
}

/// One topic's channel.
#[derive(Debug, Clone)]
pub struct ChannelSpec {
    pub topic: String,
    /// The message type's schema name (`auv::ImuSample@1`).
    pub schema_name: String,
    /// Its JSON Schema.
    pub schema: Vec<u8>,
}

/// How files are cut.
#[derive(Debug, Clone)]
pub struct LogOptions {
    /// Files go here, named `<prefix>-000.mcap`, `<prefix>-001.mcap`, …
    pub dir: PathBuf,
    pub prefix: String,
    /// A chunk is closed once it holds this many uncompressed bytes (and at every flush).
    pub chunk_bytes: u64,
    pub compress: bool,
    /// Start a new file once the current one has this many bytes.
    pub rotate_bytes: Option<u64>,
    /// Start a new file once the current one spans this many seconds of log time.
    pub rotate_ns: Option<u64>,
    /// Written into every file's `auv` metadata record.
    pub metadata: BTreeMap<String, String>,
}

/// The name of the metadata record every file starts with.
pub const METADATA_NAME: &str = "auv";
/// Its key for `CLOCK_REALTIME - CLOCK_MONOTONIC` (ns) over the recording: log times are
/// realtime, message stamps monotonic.
pub const REALTIME_MINUS_MONOTONIC_KEY: &str = "realtime_minus_monotonic_ns";

/// A recording: the current file and the ones before it.
pub struct McapLog {
    options: LogOptions,
    channels: Vec<ChannelSpec>,
    segment: Option<Segment>,
    files: Vec<PathBuf>,
    messages: u64,
    next_index: u32,
}

struct Segment {
    writer: Writer<Counting>,
    path: PathBuf,
    /// MCAP channel id of each spec, by index.
    ids: Vec<u16>,
    first_log_ns: Option<u64>,
    written: Rc<Cell<u64>>,
}

impl McapLog {
    /// Creates the directory and the first file.
    pub fn create(options: LogOptions, channels: Vec<ChannelSpec>) -> Result<Self, WriteError> {
        std::fs::create_dir_all(&options.dir).map_err(|source| WriteError::Create {
            path: options.dir.clone(),
            source,
        })?;
        let mut log = Self {
            options,
            channels,
            segment: None,
            files: Vec::new(),
            messages: 0,
            next_index: 0,
        };
        log.open_segment()?;
        Ok(log)
    }

    /// Opens the next free `<prefix>-NNN.mcap`: a restarted recorder never overwrites the file
    /// its killed predecessor left.
    fn open_segment(&mut self) -> Result<(), WriteError> {
        let name = |n: u32| {
            self.options
                .dir
                .join(format!("{}-{n:03}.mcap", self.options.prefix))
        };
        let mut index = self.next_index;
        while name(index).exists() {
            index += 1;
        }
        self.next_index = index + 1;
        let path = name(index);
        let file = File::create(&path).map_err(|source| WriteError::Create {
            path: path.clone(),
            source,
        })?;
        let mcap_error = |source| WriteError::Mcap {
            path: path.clone(),
            source,
        };
        let options = WriteOptions::new()
            .profile("")
            .library(concat!("auv-recorder ", env!("CARGO_PKG_VERSION")))
            .compression(self.options.compress.then_some(Compression::Lz4))
            .chunk_size(Some(self.options.chunk_bytes))
            .disable_seeking(true);
        let written = Rc::new(Cell::new(0));
        let sink = Counting {
            inner: BufWriter::with_capacity(1 << 20, file),
            written: Rc::clone(&written),
        };
        let mut writer = options.create(sink).map_err(mcap_error)?;
        writer
            .write_metadata(&Metadata {
                name: METADATA_NAME.into(),
                metadata: self.options.metadata.clone(),
            })
            .map_err(mcap_error)?;
        let mut ids = Vec::with_capacity(self.channels.len());
        for channel in &self.channels {
            let schema = writer
                .add_schema(&channel.schema_name, "jsonschema", &channel.schema)
                .map_err(mcap_error)?;
            let id = writer
                .add_channel(schema, &channel.topic, "json", &BTreeMap::new())
                .map_err(mcap_error)?;
            ids.push(id);
        }
        // The schemas and channels go to the file at once: every later chunk can be read.
        writer.flush().map_err(mcap_error)?;
        self.files.push(path.clone());
        self.segment = Some(Segment {
            writer,
            path,
            ids,
            first_log_ns: None,
            written,
        });
        Ok(())
    }

    /// Appends one message of channel `channel` (an index into the specs).
    pub fn write(
        &mut self,
        channel: usize,
        sequence: u32,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        if self.rotation_due(log_time_ns) {
            self.finish_segment()?;
        }
        if self.segment.is_none() {
            self.open_segment()?;
        }
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        let Some(&channel_id) = segment.ids.get(channel) else {
            return Ok(());
        };
        segment.first_log_ns.get_or_insert(log_time_ns);
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        let result = segment.writer.write_to_known_channel(&header, data);
        if let Err(source) = result {
            // A file that failed a write is not written again: the next message starts a new one.
            let path = segment.path.clone();
            self.segment = None;
            return Err(WriteError::Mcap { path, source });
        }
        self.messages += 1;
        Ok(())
    }

    fn rotation_due(&self, log_time_ns: u64) -> bool {
        let Some(segment) = &self.segment else {
            return false;
        };
        let by_size = self
            .options
            .rotate_bytes
            .is_some_and(|limit| segment.writer_bytes() >= limit);
        let by_time = self.options.rotate_ns.is_some_and(|limit| {
            segment
                .first_log_ns
                .is_some_and(|first| log_time_ns.saturating_sub(first) >= limit)
        });
        by_size || by_time
    }

    /// Closes the current chunk and writes it, whole, to the file.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        if let Err(source) = segment.writer.flush() {
            let path = segment.path.clone();
            self.segment = None;
            return Err(WriteError::Mcap { path, source });
        }
        Ok(())
    }

    fn finish_segment(&mut self) -> Result<(), WriteError> {
        if let Some(mut segment) = self.segment.take() {
            segment.writer.finish().map_err(|source| WriteError::Mcap {
                path: segment.path.clone(),
                source,
            })?;
        }
        Ok(())
    }

    /// Writes the summary and footer of the current file.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, WriteError> {
        self.finish_segment()?;
        Ok(self.files)
    }

    /// Every file so far, the current one last.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Bytes in all files so far.
    pub fn bytes(&self) -> u64 {
        let done: u64 = self.files[..self.files.len().saturating_sub(1)]
            .iter()
            .filter_map(|p| std::fs::metadata(p).ok().map(|m| m.len()))
            .sum();
        done + self.segment.as_ref().map_or(0, Segment::writer_bytes)
    }

    /// The directory files go to.
    pub fn dir(&self) -> &Path {
        &self.options.dir
    }
}

impl Segment {
    fn writer_bytes(&self) -> u64 {
        self.written.get()
    }
}

/// A file writer that counts what it wrote: the file's size, as nothing seeks. The count is
/// shared with the [`Segment`], since mcap's `Writer` owns its sink.
struct Counting {
    inner: BufWriter<File>,
    written: Rc<Cell<u64>>,
}

impl Write for Counting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.written.set(self.written.get() + n as u64);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for Counting {
    /// Only asked where it is (`disable_seeking`): the count.
    fn seek(&mut self, position: SeekFrom) -> std::io::Result<u64> {
        match position {
            SeekFrom::Current(0) => Ok(self.written.get()),
            _ => {
                self.inner.flush()?;
                let at = self.inner.get_mut().seek(position)?;
                self.written.set(at);
                Ok(at)
            }
        }
    }
}
