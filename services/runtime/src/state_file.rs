//! A service's state in shared memory, written every cycle for the process that replaces it
//! after a crash or a hang: the estimator's filter state, control's mission progress.
//!
//! The file is `/dev/shm/auv-state-<domain>-<service>`: a small `#[repr(C)]` record behind a
//! sequence counter (a seqlock), a format word and the record's stamp. Writing it is a few
//! plain stores into mapped memory, no system call, no lock, no allocation; a reader takes a
//! record only when the counter was even and unchanged across its copy, so a writer killed in
//! mid-write leaves a record that is refused, not half-read. It is not an iceoryx2 resource: it
//! outlives the process on purpose, is removed by the service's clean exit, and a reader
//! ignores one older than its age limit.

use std::fs::OpenOptions;
use std::io;
use std::marker::PhantomData;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering, fence};

/// A record that can be kept in a state file.
///
/// # Safety
/// Every bit pattern of `Self` must be a valid value (plain numbers and arrays of them, no
/// `bool`, enum, reference or pointer), since a reader copies whatever bytes the file holds.
pub unsafe trait StateRecord: Copy + 'static {
    /// Eight bytes naming the format and its version: a file of another format is refused.
    const FORMAT: u64;
}

#[repr(C)]
struct Shared<R> {
    /// Odd while a write is in progress; 0 before the first.
    seq: AtomicU64,
    format: u64,
    stamp_ns: u64,
    record: R,
}

/// The state file of `service` in `domain`.
pub fn path_for(domain: &str, service: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/auv-state-{domain}-{service}"))
}

/// A mapped state file.
struct Mapping<R> {
    ptr: *mut Shared<R>,
}

impl<R: StateRecord> Mapping<R> {
    const SIZE: usize = core::mem::size_of::<Shared<R>>();

    fn open(path: &Path, create: bool) -> io::Result<Self> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(create)
            .truncate(false)
            .open(path)?;
        let len = file.metadata()?.len();
        if create && len != Self::SIZE as u64 {
            file.set_len(Self::SIZE as u64)?;
        } else if len != Self::SIZE as u64 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{} is {len} bytes, a record of this format is {}",
                    path.display(),
                    Self::SIZE
                ),
            ));
        }
        // SAFETY: maps SIZE bytes of a file that is SIZE bytes long; the mapping stays valid
        // after the descriptor closes.
        let ptr = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                Self::SIZE,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(io::Error::last_os_error());
        }
        Ok(Self {
            ptr: ptr.cast::<Shared<R>>(),
        })
    }

    /// The sequence counter.
    fn seq(&self) -> &AtomicU64 {
        // SAFETY: the mapping is SIZE bytes, page-aligned, and lives as long as `self`; only
        // the counter is borrowed, the rest is touched through raw volatile accesses.
        unsafe { &(*self.ptr).seq }
    }
}

impl<R> Drop for Mapping<R> {
    fn drop(&mut self) {
        // SAFETY: unmapping what `open` mapped, once.
        unsafe { libc::munmap(self.ptr.cast(), core::mem::size_of::<Shared<R>>()) };
    }
}

/// The writer's side, held by the running service.
pub struct StateWriter<R: StateRecord> {
    mapping: Mapping<R>,
    path: PathBuf,
    _record: PhantomData<R>,
}

// SAFETY: the mapping is owned by this value alone in this process.
unsafe impl<R: StateRecord> Send for StateWriter<R> {}

impl<R: StateRecord> StateWriter<R> {
    /// Creates (or takes over) the state file at `path`. Read the predecessor's record first:
    /// the first [`write`](Self::write) replaces it.
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(Self {
            mapping: Mapping::open(path, true)?,
            path: path.to_owned(),
            _record: PhantomData,
        })
    }

    /// Writes `record` stamped `stamp_ns` (CLOCK_MONOTONIC): plain stores, no system call, no
    /// allocation.
    pub fn write(&mut self, stamp_ns: u64, record: &R) {
        let seq = self.mapping.seq();
        let previous = seq.load(Ordering::Relaxed);
        // Odd while writing; after a predecessor killed in mid-write (odd), skip past it.
        let odd = (previous | 1).wrapping_add(if previous & 1 == 1 { 2 } else { 0 });
        seq.store(odd, Ordering::Relaxed);
        fence(Ordering::Release);
        let shared = self.mapping.ptr;
        // SAFETY: the fields lie inside the mapping; volatile so the stores are not elided.
        unsafe {
            core::ptr::write_volatile(&raw mut (*shared).format, R::FORMAT);
            core::ptr::write_volatile(&raw mut (*shared).stamp_ns, stamp_ns);
            core::ptr::write_volatile(&raw mut (*shared).record, *record);
        }
        seq.store(odd.wrapping_add(1), Ordering::Release);
    }

    /// Removes the file (the clean exit: there is nothing to resume from).
    pub fn remove(self) -> io::Result<()> {
        std::fs::remove_file(&self.path)
    }

    /// Leaves the counter odd, as a writer killed in mid-write does (for tests of readers).
    #[doc(hidden)]
    pub fn tear(&mut self) {
        self.mapping.seq().fetch_add(1, Ordering::Relaxed);
    }
}

/// Why a state file's record was not taken.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum StateRefused {
    #[error("no state file")]
    Missing,
    #[error("unreadable: {0}")]
    Unreadable(String),
    #[error("written in mid-write or never completed")]
    Torn,
    #[error("not a record of this format")]
    Foreign,
    #[error("{age_ms} ms old (the limit is {max_age_ms} ms)")]
    Stale { age_ms: u64, max_age_ms: u64 },
}

/// Reads the record at `path`, with its stamp, if it is complete, of this format and no older
/// than `max_age_ns` at `now_ns` (CLOCK_MONOTONIC).
pub fn read<R: StateRecord>(
    path: &Path,
    now_ns: u64,
    max_age_ns: u64,
) -> Result<(u64, R), StateRefused> {
    let mapping = Mapping::<R>::open(path, false).map_err(|e| match e.kind() {
        io::ErrorKind::NotFound => StateRefused::Missing,
        _ => StateRefused::Unreadable(e.to_string()),
    })?;
    let before = mapping.seq().load(Ordering::Acquire);
    let shared = mapping.ptr;
    // SAFETY: the fields lie inside the mapping, and every bit pattern is a valid `R`
    // (`StateRecord`); a concurrent writer is caught by the counter.
    let (format, stamp_ns, record) = unsafe {
        (
            core::ptr::read_volatile(&raw const (*shared).format),
            core::ptr::read_volatile(&raw const (*shared).stamp_ns),
            core::ptr::read_volatile(&raw const (*shared).record),
        )
    };
    fence(Ordering::Acquire);
    let after = mapping.seq().load(Ordering::Relaxed);
    if before == 0 || before & 1 == 1 || before != after {
        return Err(StateRefused::Torn);
    }
    if format != R::FORMAT {
        return Err(StateRefused::Foreign);
    }
    let age_ns = now_ns.saturating_sub(stamp_ns);
    if age_ns > max_age_ns || stamp_ns > now_ns {
        return Err(StateRefused::Stale {
            age_ms: age_ns / 1_000_000,
            max_age_ms: max_age_ns / 1_000_000,
        });
    }
    Ok((stamp_ns, record))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, PartialEq)]
    #[repr(C)]
    struct Progress {
        index: u32,
        id: u32,
        value: f64,
    }
    // SAFETY: plain numbers.
    unsafe impl StateRecord for Progress {
        const FORMAT: u64 = u64::from_le_bytes(*b"TESTREC1");
    }

    #[derive(Debug, Clone, Copy, PartialEq)]
    #[repr(C)]
    struct Other {
        index: u32,
        id: u32,
        value: f64,
    }
    // SAFETY: plain numbers.
    unsafe impl StateRecord for Other {
        const FORMAT: u64 = u64::from_le_bytes(*b"TESTREC2");
    }

    fn temp_path(tag: &str) -> PathBuf {
        std::env::temp_dir().join(format!("auv-state-file-{}-{tag}", std::process::id()))
    }

    const RECORD: Progress = Progress {
        index: 3,
        id: 7,
        value: 1.5,
    };

    #[test]
    fn a_written_record_is_read_back_by_another_mapping_until_removed() {
        let path = temp_path("roundtrip");
        let mut writer = StateWriter::<Progress>::create(&path).unwrap();
        assert_eq!(
            read::<Progress>(&path, 1_000, u64::MAX),
            Err(StateRefused::Torn),
            "never written"
        );
        writer.write(500, &Progress { index: 1, ..RECORD });
        writer.write(900, &RECORD);
        assert_eq!(read(&path, 1_000, u64::MAX), Ok((900, RECORD)));
        // A successor takes the file over without losing the record before its first write.
        drop(writer);
        let writer = StateWriter::<Progress>::create(&path).unwrap();
        assert_eq!(read(&path, 1_000, u64::MAX), Ok((900, RECORD)));
        writer.remove().unwrap();
        assert_eq!(
            read::<Progress>(&path, 1_000, u64::MAX),
            Err(StateRefused::Missing)
        );
    }

    #[test]
    fn stale_torn_foreign_and_misshapen_records_are_refused() {
        let path = temp_path("refused");
        let mut writer = StateWriter::<Progress>::create(&path).unwrap();
        writer.write(1_000_000_000, &RECORD);
        assert_eq!(
            read::<Progress>(&path, 7_000_000_000, 5_000_000_000),
            Err(StateRefused::Stale {
                age_ms: 6000,
                max_age_ms: 5000
            })
        );
        assert_eq!(
            read::<Progress>(&path, 500, u64::MAX),
            Err(StateRefused::Stale {
                age_ms: 0,
                max_age_ms: u64::MAX / 1_000_000
            }),
            "stamped after now: from before a reboot"
        );
        assert_eq!(
            read::<Other>(&path, 1_000_000_000, u64::MAX),
            Err(StateRefused::Foreign)
        );
        writer.tear();
        assert_eq!(
            read::<Progress>(&path, 1_000_000_000, u64::MAX),
            Err(StateRefused::Torn)
        );
        // The next write skips past the torn one and is taken.
        writer.write(1_000_000_000, &RECORD);
        assert_eq!(
            read(&path, 1_000_000_000, u64::MAX),
            Ok((1_000_000_000, RECORD))
        );
        drop(writer);
        std::fs::write(&path, b"short").unwrap();
        assert!(matches!(
            read::<Progress>(&path, 0, u64::MAX),
            Err(StateRefused::Unreadable(_))
        ));
        std::fs::remove_file(&path).unwrap();
    }
}
