//! MAVLink 2 message signing on the way in: the signature checked with the vehicle's key, and
//! replay protection that outlives a restart and needs no clock.
//!
//! A signed frame carries a 48-bit timestamp (10 µs units since 2015, from the sender's clock)
//! and the link id of its stream; a stream is (link id, system id, component id). A frame is
//! taken when its signature is valid and its timestamp is newer than the last one taken from its
//! stream; a stream not heard before must be newer than the newest timestamp taken from any
//! stream (less `new_stream_window_s`). The vehicle's own clock plays no part: mavlink's
//! `SigningData` accepts a new stream within a minute of the system clock, so a vehicle at sea
//! without time sync would take old captures, and it keeps its state in memory only, so every
//! capture replays after a restart.
//!
//! The state (each stream's last timestamp and the newest of all) is kept in a file of the
//! state folder, written atomically (a temporary file, fsync, rename, fsync of the folder):
//! at once after a frame that changes the vehicle was taken, else at most once a second, and at
//! exit. Writing it allocates nothing, so the loop stays allocation-free.

use mavlink::MAVLinkV2MessageRaw;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Streams remembered; past this the least recently heard one is forgotten (a forgotten
/// stream must then beat the newest timestamp of all, as a new one).
pub const MAX_STREAMS: usize = 32;

/// One stream's last timestamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stream {
    pub link_id: u8,
    pub system_id: u32,
    pub component_id: u8,
    pub timestamp: u64,
}

/// What became of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Not signed (or MAVLink 1).
    Unsigned,
    /// Signed with the key and newer than its stream: taken.
    Valid,
    /// Signed, but not with the vehicle's key (or altered).
    BadSignature,
    /// A valid signature with a timestamp not newer than the stream's last (or, for a new
    /// stream, than the newest of all): a replay.
    Replayed,
}

/// The replay state: every stream's last timestamp and the newest of all.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayState {
    streams: [Stream; MAX_STREAMS],
    count: usize,
    /// The newest timestamp taken from any stream.
    pub newest: u64,
}

impl Default for ReplayState {
    fn default() -> Self {
        Self {
            streams: [Stream::default(); MAX_STREAMS],
            count: 0,
            newest: 0,
        }
    }
}

/// The state file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StateFileError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {what}")]
    Parse {
        path: PathBuf,
        line: usize,
        what: String,
    },
}

const FILE_HEADER: &[u8] =
    b"# auv-telemetry: the MAVLink signing replay state (last timestamp per stream). \
Deleting it lets old captured frames be replayed once.\n";

impl ReplayState {
    pub fn streams(&self) -> &[Stream] {
        &self.streams[..self.count]
    }

    fn find(&self, link_id: u8, system_id: u32, component_id: u8) -> Option<usize> {
        self.streams().iter().position(|s| {
            s.link_id == link_id && s.system_id == system_id && s.component_id == component_id
        })
    }

    /// Whether a frame of this stream stamped `timestamp` would be new (`window`: how far
    /// below the newest of all a stream not heard before may be, in 10 µs units).
    pub fn is_new(
        &self,
        link_id: u8,
        system_id: u32,
        component_id: u8,
        timestamp: u64,
        window: u64,
    ) -> bool {
        match self.find(link_id, system_id, component_id) {
            Some(i) => timestamp > self.streams[i].timestamp,
            None => timestamp.saturating_add(window) > self.newest,
        }
    }

    /// Takes `timestamp` as the stream's last (and the newest of all, when it is).
    pub fn record(&mut self, link_id: u8, system_id: u32, component_id: u8, timestamp: u64) {
        let stream = Stream {
            link_id,
            system_id,
            component_id,
            timestamp,
        };
        match self.find(link_id, system_id, component_id) {
            Some(i) => self.streams[i].timestamp = timestamp,
            None if self.count < MAX_STREAMS => {
                self.streams[self.count] = stream;
                self.count += 1;
            }
            None => {
                // Forget the stream heard longest ago (the lowest timestamp).
                let oldest = (0..self.count)
                    .min_by_key(|&i| self.streams[i].timestamp)
                    .unwrap_or(0);
                self.streams[oldest] = stream;
            }
        }
        self.newest = self.newest.max(timestamp);
    }

    /// The state as the file holds it, written into `out`; returns the length (`None` when it
    /// does not fit).
    fn write_into(&self, out: &mut [u8]) -> Option<usize> {
        let len = out.len();
        let mut cursor = &mut out[..];
        cursor.write_all(FILE_HEADER).ok()?;
        writeln!(cursor, "newest {}", self.newest).ok()?;
        for s in self.streams() {
            writeln!(
                cursor,
                "stream {} {} {} {}",
                s.link_id, s.system_id, s.component_id, s.timestamp
            )
            .ok()?;
        }
        Some(len - cursor.len())
    }

    /// Parses the file's text; `path` is for the errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, StateFileError> {
        let mut state = Self::default();
        for (index, line) in text.lines().enumerate() {
            let error = |what: &str| StateFileError::Parse {
                path: path.to_owned(),
                line: index + 1,
                what: what.to_owned(),
            };
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut words = line.split_ascii_whitespace();
            let number = |word: Option<&str>| -> Result<u64, StateFileError> {
                word.and_then(|w| w.parse().ok())
                    .ok_or_else(|| error("expected a number"))
            };
            match words.next() {
                Some("newest") => state.newest = state.newest.max(number(words.next())?),
                Some("stream") => {
                    let link = u8::try_from(number(words.next())?)
                        .map_err(|_| error("link id past 255"))?;
                    let system = u32::try_from(number(words.next())?)
                        .map_err(|_| error("system id past u32"))?;
                    let component = u8::try_from(number(words.next())?)
                        .map_err(|_| error("component id past 255"))?;
                    let timestamp = number(words.next())?;
                    state.record(link, system, component, timestamp);
                }
                _ => {
                    return Err(error(
                        "expected `newest N` or `stream LINK SYSTEM COMPONENT N`",
                    ));
                }
            }
            if words.next().is_some() {
                return Err(error("unexpected text after the numbers"));
            }
        }
        Ok(state)
    }
}

/// Largest state file: the header and every stream at full width.
const FILE_BYTES: usize = 4096;
const _: () = assert!(FILE_HEADER.len() + 28 + MAX_STREAMS * 48 <= FILE_BYTES);

/// The state file and its temporary twin, with a buffer to write it from.
#[derive(Debug)]
pub struct StateFile {
    path: PathBuf,
    tmp: PathBuf,
    dir: PathBuf,
    buffer: Box<[u8; FILE_BYTES]>,
}

impl StateFile {
    /// The state file in `state_dir` (created if missing).
    pub fn in_dir(state_dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(state_dir)?;
        Ok(Self {
            path: state_dir.join("telemetry.signing-state"),
            tmp: state_dir.join("telemetry.signing-state.tmp"),
            dir: state_dir.to_owned(),
            buffer: Box::new([0; FILE_BYTES]),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The state kept by a predecessor; empty when there is no file.
    pub fn load(&self) -> Result<ReplayState, StateFileError> {
        match std::fs::read_to_string(&self.path) {
            Ok(text) => ReplayState::parse(&text, &self.path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(ReplayState::default()),
            Err(source) => Err(StateFileError::Read {
                path: self.path.clone(),
                source,
            }),
        }
    }

    /// Writes `state` atomically and durably; allocation-free (the paths are short enough for
    /// the standard library to pass them to the kernel from the stack).
    pub fn save(&mut self, state: &ReplayState) -> std::io::Result<()> {
        let len = state
            .write_into(&mut self.buffer[..])
            .ok_or_else(|| std::io::Error::other("the signing state does not fit its buffer"))?;
        {
            let mut file = std::fs::File::create(&self.tmp)?;
            file.write_all(&self.buffer[..len])?;
            file.sync_all()?;
        }
        std::fs::rename(&self.tmp, &self.path)?;
        std::fs::File::open(&self.dir)?.sync_all()
    }
}

/// The inbound check: the key, the replay state, and where it is kept.
#[derive(Debug)]
pub struct SignatureCheck {
    key: [u8; 32],
    pub state: ReplayState,
    /// 10 µs units.
    window: u64,
    /// Changed since the last save.
    dirty: bool,
    last_save_ns: u64,
    file: Option<StateFile>,
    pub save_errors: u64,
}

/// How often the state is saved while frames are taken (ns), besides at once after a command.
pub const SAVE_PERIOD_NS: u64 = 1_000_000_000;

impl SignatureCheck {
    /// A check with `key`, starting from `state` (a predecessor's), keeping it in `file`.
    pub fn new(
        key: [u8; 32],
        state: ReplayState,
        new_stream_window_s: f64,
        file: Option<StateFile>,
    ) -> Self {
        Self {
            key,
            state,
            window: (new_stream_window_s.clamp(0.0, 60.0) * 100_000.0) as u64,
            dirty: false,
            last_save_ns: 0,
            file,
            save_errors: 0,
        }
    }

    /// Checks one frame; a valid and new one is recorded (not yet saved: [`Self::save_if_due`],
    /// [`Self::save_now`]).
    pub fn verify(&mut self, frame: &MAVLinkV2MessageRaw) -> Verdict {
        const IFLAG_SIGNED: u8 = 0x01;
        if frame.incompatibility_flags() & IFLAG_SIGNED == 0 {
            return Verdict::Unsigned;
        }
        let mut signature = [0u8; 6];
        frame.calculate_signature(&self.key, &mut signature);
        if signature != frame.signature_value() {
            return Verdict::BadSignature;
        }
        let (link, system, component, timestamp) = (
            frame.signature_link_id(),
            frame.system_id(),
            frame.component_id(),
            frame.signature_timestamp(),
        );
        if !self
            .state
            .is_new(link, system, component, timestamp, self.window)
        {
            return Verdict::Replayed;
        }
        self.state.record(link, system, component, timestamp);
        self.dirty = true;
        Verdict::Valid
    }

    /// Saves the state now if it changed (after a frame that changes the vehicle was taken:
    /// a capture of it must not replay after a crash).
    pub fn save_now(&mut self, now_ns: u64) -> std::io::Result<()> {
        if !self.dirty {
            return Ok(());
        }
        self.last_save_ns = now_ns;
        let Some(file) = &mut self.file else {
            self.dirty = false;
            return Ok(());
        };
        match file.save(&self.state) {
            Ok(()) => {
                self.dirty = false;
                Ok(())
            }
            Err(e) => {
                self.save_errors += 1;
                Err(e)
            }
        }
    }

    /// Saves the state if it changed and the last save is [`SAVE_PERIOD_NS`] old.
    pub fn save_if_due(&mut self, now_ns: u64) -> std::io::Result<()> {
        if self.dirty && now_ns.saturating_sub(self.last_save_ns) >= SAVE_PERIOD_NS {
            self.save_now(now_ns)
        } else {
            Ok(())
        }
    }

    pub fn file_path(&self) -> Option<&Path> {
        self.file.as_ref().map(StateFile::path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_takes_only_newer_timestamps_and_a_new_one_must_beat_the_newest() {
        let mut state = ReplayState::default();
        assert!(state.is_new(1, 255, 190, 5, 0));
        state.record(1, 255, 190, 1000);
        assert!(!state.is_new(1, 255, 190, 1000, 0));
        assert!(state.is_new(1, 255, 190, 1001, 0));
        // Another stream, never heard: only past the newest of all.
        assert!(!state.is_new(2, 255, 190, 900, 0));
        assert!(state.is_new(2, 255, 190, 1001, 0));
        // ... or within the window below it.
        assert!(state.is_new(2, 255, 190, 900, 200));
        assert!(!state.is_new(2, 255, 190, 700, 200));
    }

    #[test]
    fn the_state_survives_the_file_and_a_full_table_forgets_the_oldest_stream() {
        let dir = std::env::temp_dir().join(format!("auv-signing-state-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut file = StateFile::in_dir(&dir).unwrap();
        assert_eq!(file.load().unwrap(), ReplayState::default());
        let mut state = ReplayState::default();
        for i in 0..MAX_STREAMS as u32 + 1 {
            state.record(0, 1000 + i, 1, 10_000 + u64::from(i));
        }
        assert_eq!(state.streams().len(), MAX_STREAMS);
        assert!(
            state.streams().iter().all(|s| s.system_id != 1000),
            "the oldest is gone"
        );
        file.save(&state).unwrap();
        let back = file.load().unwrap();
        assert_eq!(back, state);
        assert!(!dir.join("telemetry.signing-state.tmp").exists());
        std::fs::write(file.path(), "newest 12\nstream 1 2\n").unwrap();
        let error = file.load().unwrap_err().to_string();
        assert!(error.contains("line 2"), "{error}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
