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
//!
//! Power cuts. A flushed chunk is in the kernel's page cache, not yet on the medium;
//! [`McapLog::sync`] (every `--fsync-ms`, 5 s by default) makes it durable with `fdatasync`.
//! A power cut loses at most what came after the last sync.
//!
//! Failed writes. A write, flush or new file that fails (a full disk, an I/O error) pauses the
//! log: the failed file is left as it is (readable up to its last whole chunk), messages are
//! dropped and counted ([`Outage::dropped`]) without touching the disk, and a new file is tried
//! after a back-off that doubles from [`LogOptions::retry_min_ns`] to
//! [`LogOptions::retry_max_ns`]. A new file that cannot be opened whole (header, schemas and
//! channels) is removed, so a full disk never collects header-only files.

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, ErrorKind, Seek, SeekFrom, Write};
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
    #[error("syncing {path} to disk: {source}")]
    Sync {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Not written: the log is paused after a failed write until its next retry (see
    /// [`McapLog::outage`]). Carries nothing, so dropping a message allocates nothing.
    #[error("the recording is paused after a failed write")]
    Paused,
}

impl WriteError {
    /// The file system is full (ENOSPC, or a quota: EDQUOT).
    pub fn is_disk_full(&self) -> bool {
        let io = match self {
            Self::Create { source, .. } | Self::Sync { source, .. } => Some(source),
            Self::Mcap {
                source: mcap::McapError::Io(source),
                ..
            } => Some(source),
            _ => None,
        };
        io.is_some_and(|e| matches!(e.kind(), ErrorKind::StorageFull | ErrorKind::QuotaExceeded))
    }
}

/// Where a file's bytes go: a [`File`], or in tests a stand-in that fails as a full disk does.
pub trait SegmentSink: Write {
    /// Makes what was written durable (`fdatasync` for a file).
    fn sync(&mut self) -> std::io::Result<()>;
}

impl SegmentSink for File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_data()
    }
}

/// Creates the sink of a new file at a path ([`McapLog::create_with`]).
pub type OpenSink = Box<dyn FnMut(&Path) -> std::io::Result<Box<dyn SegmentSink>>>;

/// The default [`OpenSink`]: creates the file and syncs its directory, so the file's name
/// survives a power cut as well as the data a later sync makes durable.
fn create_file(path: &Path) -> std::io::Result<Box<dyn SegmentSink>> {
    let file = File::create(path)?;
    if let Some(dir) = path.parent() {
        File::open(dir)?.sync_all()?;
    }
    Ok(Box::new(file))
}

/// A pause after a failed write: nothing is written until `retry_at_ns`, when a new file is
/// tried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outage {
    /// The failure was a full file system (else another I/O error).
    pub disk_full: bool,
    /// When the first failure happened (the log's clock, ns).
    pub since_ns: u64,
    /// When the next new file is tried.
    pub retry_at_ns: u64,
    /// The wait before the retry after this one.
    backoff_ns: u64,
    /// Messages refused since the failure ([`WriteError::Paused`]); those of a chunk torn by
    /// the failure are not counted.
    pub dropped: u64,
}

/// How often the recorder writes its open chunk to the file (`--flush-ms`: what a SIGKILL can
/// lose) and makes the file durable (`--fsync-ms`: what a power cut can lose).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cadence {
    pub flush_ns: u64,
    pub fsync_ns: u64,
}

/// A [`Cadence`] that cannot be used, naming the argument.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CadenceError {
    #[error("--flush-ms {0}: must be 1 to {max} ms", max = Cadence::MAX_MS)]
    Flush(u64),
    #[error(
        "--fsync-ms {fsync_ms}: must be at least --flush-ms ({flush_ms}) and at most {max} ms",
        max = Cadence::MAX_MS
    )]
    Fsync { fsync_ms: u64, flush_ms: u64 },
}

impl Cadence {
    /// The longest interval either may have: 10 min.
    pub const MAX_MS: u64 = 600_000;

    /// Checks `--flush-ms` and `--fsync-ms`: each 1 ms to 10 min, and a sync no more often
    /// than a flush (a sync writes the open chunk first, so more often would only shrink
    /// chunks).
    pub fn new(flush_ms: u64, fsync_ms: u64) -> Result<Self, CadenceError> {
        if !(1..=Self::MAX_MS).contains(&flush_ms) {
            return Err(CadenceError::Flush(flush_ms));
        }
        if !(flush_ms..=Self::MAX_MS).contains(&fsync_ms) {
            return Err(CadenceError::Fsync { fsync_ms, flush_ms });
        }
        Ok(Self {
            flush_ns: flush_ms * 1_000_000,
            fsync_ns: fsync_ms * 1_000_000,
        })
    }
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
    /// After a failed write, the first retry comes this long after it…
    pub retry_min_ns: u64,
    /// …and each later one twice as long after the one before, up to this.
    pub retry_max_ns: u64,
}

impl LogOptions {
    /// The default back-off after a failed write: the first retry after 250 ms, then doubling
    /// up to 5 s (so a full disk costs one attempted file per 5 s, not one per message).
    pub const RETRY_MIN_NS: u64 = 250_000_000;
    pub const RETRY_MAX_NS: u64 = 5_000_000_000;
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
    open: OpenSink,
    clock_ns: fn() -> u64,
    outage: Option<Outage>,
}

struct Segment {
    writer: Writer<Counting>,
    path: PathBuf,
    /// MCAP channel id of each spec, by index.
    ids: Vec<u16>,
    first_log_ns: Option<u64>,
    written: Rc<Cell<u64>>,
    /// Set by [`McapLog::sync`]: the sink's next flush also syncs.
    sync_requested: Rc<Cell<bool>>,
}

impl McapLog {
    /// Creates the directory and the first file.
    pub fn create(options: LogOptions, channels: Vec<ChannelSpec>) -> Result<Self, WriteError> {
        Self::create_with(
            options,
            channels,
            Box::new(create_file),
            auv_runtime::monotonic_ns,
        )
    }

    /// [`Self::create`] with the files' sinks made by `open` and the back-off timed by
    /// `clock_ns`. A first file that fails for a full disk starts the log paused, not failed:
    /// the recorder waits for space instead of crash-looping.
    pub fn create_with(
        options: LogOptions,
        channels: Vec<ChannelSpec>,
        open: OpenSink,
        clock_ns: fn() -> u64,
    ) -> Result<Self, WriteError> {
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
            open,
            clock_ns,
            outage: None,
        };
        if let Err(error) = log.open_segment() {
            if !error.is_disk_full() {
                return Err(error);
            }
            log.fail(&error);
        }
        Ok(log)
    }

    /// The pause the log is in after a failed write, if any.
    pub fn outage(&self) -> Option<&Outage> {
        self.outage.as_ref()
    }

    /// [`Self::fail`], then hands `error` back.
    fn failed(&mut self, error: WriteError) -> Result<(), WriteError> {
        self.fail(&error);
        Err(error)
    }

    /// Pauses the log after `error`: drops the current file (left as it is) and schedules a
    /// retry, each one twice as far off as the one before.
    fn fail(&mut self, error: &WriteError) {
        self.segment = None;
        let now_ns = (self.clock_ns)();
        let min_ns = self.options.retry_min_ns.max(1);
        let max_ns = self.options.retry_max_ns.max(min_ns);
        let outage = self.outage.get_or_insert(Outage {
            disk_full: false,
            since_ns: now_ns,
            retry_at_ns: now_ns,
            backoff_ns: min_ns,
            dropped: 0,
        });
        outage.disk_full = error.is_disk_full();
        outage.retry_at_ns = now_ns.saturating_add(outage.backoff_ns);
        outage.backoff_ns = outage.backoff_ns.saturating_mul(2).min(max_ns);
    }

    /// While paused: `Err(Paused)` before the retry time; at it, a new file (ending the
    /// outage) or the reason there is none (the outage goes on).
    fn resume(&mut self) -> Result<(), WriteError> {
        let Some(outage) = self.outage.as_mut() else {
            return Ok(());
        };
        if (self.clock_ns)() < outage.retry_at_ns {
            outage.dropped += 1;
            return Err(WriteError::Paused);
        }
        match self.open_segment() {
            Ok(()) => {
                self.outage = None;
                Ok(())
            }
            Err(error) => self.failed(error),
        }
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
        let path = name(index);
        let sink = match (self.open)(&path) {
            Ok(sink) => sink,
            Err(source) => {
                // The name was free: whatever the failed open left there is of no use.
                let _ = std::fs::remove_file(&path);
                return Err(WriteError::Create { path, source });
            }
        };
        let segment = self.start_segment(sink, path.clone());
        match segment {
            Ok(segment) => {
                self.next_index = index + 1;
                self.files.push(path);
                self.segment = Some(segment);
                Ok(())
            }
            Err(error) => {
                // A file without its header, schemas and channels whole is of no use: remove
                // it, and try the same name next time.
                let _ = std::fs::remove_file(&path);
                Err(error)
            }
        }
    }

    /// Writes the start of a file to `sink`: header, metadata, schemas and channels.
    fn start_segment(
        &self,
        sink: Box<dyn SegmentSink>,
        path: PathBuf,
    ) -> Result<Segment, WriteError> {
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
        let sync_requested = Rc::new(Cell::new(false));
        let sink = Counting {
            inner: BufWriter::with_capacity(1 << 20, sink),
            written: Rc::clone(&written),
            sync_requested: Rc::clone(&sync_requested),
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
        Ok(Segment {
            writer,
            path,
            ids,
            first_log_ns: None,
            written,
            sync_requested,
        })
    }

    /// Appends one message of channel `channel` (an index into the specs). While the log is
    /// paused after a failed write this is `Err(Paused)`, or at the retry time an attempt at a
    /// new file.
    pub fn write(
        &mut self,
        channel: usize,
        sequence: u32,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        self.resume()?;
        if self.rotation_due(log_time_ns)
            && let Err(error) = self.finish_segment()
        {
            return self.failed(error);
        }
        if self.segment.is_none()
            && let Err(error) = self.open_segment()
        {
            return self.failed(error);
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
            // A file that failed a write is not written again: after the back-off a new one.
            let path = segment.path.clone();
            return self.failed(WriteError::Mcap { path, source });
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

    /// Closes the current chunk and writes it, whole, to the file (the kernel's page cache).
    /// Nothing to do while paused.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.flush_inner(false)
    }

    /// [`Self::flush`], then makes the file durable (`fdatasync`): what a power cut cannot
    /// take any more.
    pub fn sync(&mut self) -> Result<(), WriteError> {
        self.flush_inner(true)
    }

    fn flush_inner(&mut self, sync: bool) -> Result<(), WriteError> {
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        segment.sync_requested.set(sync);
        let result = segment.writer.flush();
        segment.sync_requested.set(false);
        if let Err(source) = result {
            let path = segment.path.clone();
            return self.failed(WriteError::Mcap { path, source });
        }
        Ok(())
    }

    /// Writes the summary and footer of the current file, and syncs it.
    fn finish_segment(&mut self) -> Result<(), WriteError> {
        if let Some(mut segment) = self.segment.take() {
            let mcap_error = |source| WriteError::Mcap {
                path: segment.path.clone(),
                source,
            };
            segment.writer.finish().map_err(mcap_error)?;
            let mut sink = segment.writer.into_inner();
            sink.sync_requested.set(true);
            sink.flush()
                .map_err(|source| mcap_error(mcap::McapError::Io(source)))?;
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
        // The open file's size is the count; a closed or failed one's is on disk.
        let closed = self.files.len() - usize::from(self.segment.is_some());
        let done: u64 = self.files[..closed]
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

/// A file writer that counts what it wrote: the file's size, as nothing seeks. The count and
/// the sync request are shared with the [`Segment`], since mcap's `Writer` owns its sink.
struct Counting {
    inner: BufWriter<Box<dyn SegmentSink>>,
    written: Rc<Cell<u64>>,
    sync_requested: Rc<Cell<bool>>,
}

impl Write for Counting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.written.set(self.written.get() + n as u64);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.sync_requested.get() {
            self.inner.get_mut().sync()?;
        }
        Ok(())
    }
}

impl Seek for Counting {
    /// Only asked where it is (`disable_seeking`): the count.
    fn seek(&mut self, position: SeekFrom) -> std::io::Result<u64> {
        match position {
            SeekFrom::Current(0) => Ok(self.written.get()),
            _ => Err(std::io::Error::new(
                ErrorKind::Unsupported,
                "the recorder's files are written without seeking",
            )),
        }
    }
}
