//! The estimator's checkpoint in shared memory: the filter state, written every cycle, for the
//! process that replaces this one after a crash or a hang.
//!
//! A restarted estimator that had to align again would need the vehicle at rest, which in
//! flight means surfacing and waiting for the swell to let it be still (a minute in the
//! simulator). With the checkpoint it resumes from its predecessor's last state instead, the
//! gap coasted with the filter's gap noise, and the aids pull it in.
//!
//! The file is `/dev/shm/auv-state-<domain>-estimator`: a small `#[repr(C)]` record behind a
//! sequence counter (a seqlock). Writing it is a few plain stores into mapped memory, no system
//! call, no lock, no allocation; a reader takes a record only when the counter was even and
//! unchanged across its copy, so a writer killed in mid-write leaves a record that is refused,
//! not half-read. It is not an iceoryx2 resource: it outlives the process on purpose, is
//! removed by the estimator's clean exit, and one older than the configured age is ignored.

use crate::filter::{Checkpoint, InitialState};
use std::fs::OpenOptions;
use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering, fence};

const MAGIC: u64 = u64::from_le_bytes(*b"AUVNAV01");

#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct Record {
    magic: u64,
    stamp_ns: u64,
    position_ned_m: [f64; 3],
    velocity_ned_mps: [f64; 3],
    attitude_wxyz: [f64; 4],
    gyro_bias_radps: [f64; 3],
    accel_bias_mps2: [f64; 3],
    sigma: [f64; 15],
}

#[repr(C)]
struct Shared {
    /// Odd while a write is in progress; 0 before the first.
    seq: AtomicU64,
    record: Record,
}

const SIZE: usize = core::mem::size_of::<Shared>();

/// The checkpoint path of `domain`.
pub fn path_for(domain: &str) -> PathBuf {
    PathBuf::from(format!("/dev/shm/auv-state-{domain}-estimator"))
}

/// A mapped checkpoint file.
struct Mapping {
    ptr: *mut Shared,
}

impl Mapping {
    fn open(path: &Path, create: bool) -> io::Result<Self> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(create)
            .truncate(false)
            .open(path)?;
        let len = file.metadata()?.len();
        if create && len != SIZE as u64 {
            file.set_len(SIZE as u64)?;
        } else if len != SIZE as u64 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("{} is {len} bytes, a checkpoint is {SIZE}", path.display()),
            ));
        }
        // SAFETY: maps SIZE bytes of a file that is SIZE bytes long; the mapping stays valid
        // after the descriptor closes.
        let ptr = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                SIZE,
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
            ptr: ptr.cast::<Shared>(),
        })
    }

    /// The sequence counter.
    fn seq(&self) -> &AtomicU64 {
        // SAFETY: the mapping is SIZE bytes, page-aligned, and lives as long as `self`; only
        // the counter is borrowed, the record is touched through raw volatile copies.
        unsafe { &(*self.ptr).seq }
    }

    fn record(&self) -> *mut Record {
        // SAFETY: a field address inside the mapping; nothing is dereferenced here.
        unsafe { &raw mut (*self.ptr).record }
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: unmapping what `open` mapped, once.
        unsafe { libc::munmap(self.ptr.cast(), SIZE) };
    }
}

/// The writer's side, held by the running estimator.
pub struct CheckpointWriter {
    mapping: Mapping,
    path: PathBuf,
}

// SAFETY: the mapping is owned by this value alone in this process.
unsafe impl Send for CheckpointWriter {}

impl CheckpointWriter {
    /// Creates (or takes over) the checkpoint file at `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(Self {
            mapping: Mapping::open(path, true)?,
            path: path.to_owned(),
        })
    }

    /// Writes `checkpoint`: plain stores, no system call, no allocation.
    pub fn write(&mut self, checkpoint: &Checkpoint) {
        let s = &checkpoint.state;
        let record = Record {
            magic: MAGIC,
            stamp_ns: s.stamp_ns,
            position_ned_m: s.position_ned_m,
            velocity_ned_mps: s.velocity_ned_mps,
            attitude_wxyz: s.attitude_wxyz,
            gyro_bias_radps: s.gyro_bias_radps,
            accel_bias_mps2: s.accel_bias_mps2,
            sigma: checkpoint.sigma,
        };
        let seq = self.mapping.seq();
        let previous = seq.load(Ordering::Relaxed);
        // Odd while writing; after a predecessor killed in mid-write (odd), skip past it.
        let odd = (previous | 1).wrapping_add(if previous & 1 == 1 { 2 } else { 0 });
        seq.store(odd, Ordering::Relaxed);
        fence(Ordering::Release);
        // SAFETY: the record lies inside the mapping; volatile so the stores are not elided.
        unsafe { core::ptr::write_volatile(self.mapping.record(), record) };
        seq.store(odd.wrapping_add(1), Ordering::Release);
    }

    /// Removes the file (the clean exit: there is nothing to resume from).
    pub fn remove(self) -> io::Result<()> {
        std::fs::remove_file(&self.path)
    }
}

/// Why a checkpoint was not taken.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CheckpointRefused {
    #[error("no checkpoint")]
    Missing,
    #[error("unreadable: {0}")]
    Unreadable(String),
    #[error("written in mid-write or never completed")]
    Torn,
    #[error("not a checkpoint of this format")]
    Foreign,
    #[error("{age_ms} ms old (the limit is {max_age_ms} ms)")]
    Stale { age_ms: u64, max_age_ms: u64 },
    #[error("holds non-finite values")]
    NonFinite,
}

/// Reads the checkpoint at `path` if it is complete, of this format, finite and no older than
/// `max_age_ns` at `now_ns` (CLOCK_MONOTONIC).
pub fn read(path: &Path, now_ns: u64, max_age_ns: u64) -> Result<Checkpoint, CheckpointRefused> {
    let mapping = Mapping::open(path, false).map_err(|e| match e.kind() {
        io::ErrorKind::NotFound => CheckpointRefused::Missing,
        _ => CheckpointRefused::Unreadable(e.to_string()),
    })?;
    let before = mapping.seq().load(Ordering::Acquire);
    // SAFETY: the record lies inside the mapping; a concurrent writer is caught by the counter.
    let record = unsafe { core::ptr::read_volatile(mapping.record()) };
    fence(Ordering::Acquire);
    let after = mapping.seq().load(Ordering::Relaxed);
    if before == 0 || before & 1 == 1 || before != after {
        return Err(CheckpointRefused::Torn);
    }
    if record.magic != MAGIC {
        return Err(CheckpointRefused::Foreign);
    }
    let age_ns = now_ns.saturating_sub(record.stamp_ns);
    if age_ns > max_age_ns || record.stamp_ns > now_ns {
        return Err(CheckpointRefused::Stale {
            age_ms: age_ns / 1_000_000,
            max_age_ms: max_age_ns / 1_000_000,
        });
    }
    let values = record
        .position_ned_m
        .iter()
        .chain(&record.velocity_ned_mps)
        .chain(&record.attitude_wxyz)
        .chain(&record.gyro_bias_radps)
        .chain(&record.accel_bias_mps2)
        .chain(&record.sigma);
    if !values.clone().all(|v| v.is_finite()) {
        return Err(CheckpointRefused::NonFinite);
    }
    Ok(Checkpoint {
        state: InitialState {
            stamp_ns: record.stamp_ns,
            position_ned_m: record.position_ned_m,
            velocity_ned_mps: record.velocity_ned_mps,
            attitude_wxyz: record.attitude_wxyz,
            gyro_bias_radps: record.gyro_bias_radps,
            accel_bias_mps2: record.accel_bias_mps2,
        },
        sigma: record.sigma,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checkpoint(stamp_ns: u64) -> Checkpoint {
        Checkpoint {
            state: InitialState {
                stamp_ns,
                position_ned_m: [10.0, -5.0, 2.0],
                velocity_ned_mps: [1.0, 0.1, 0.0],
                attitude_wxyz: [1.0, 0.0, 0.0, 0.0],
                gyro_bias_radps: [1e-3, -2e-3, 3e-4],
                accel_bias_mps2: [0.01, 0.0, -0.02],
            },
            sigma: [0.5; 15],
        }
    }

    fn temp_path(tag: &str) -> PathBuf {
        std::env::temp_dir().join(format!("auv-checkpoint-{}-{tag}", std::process::id()))
    }

    #[test]
    fn a_written_checkpoint_is_read_back_by_another_mapping() {
        let path = temp_path("roundtrip");
        let mut writer = CheckpointWriter::create(&path).unwrap();
        assert_eq!(
            read(&path, 1_000, u64::MAX),
            Err(CheckpointRefused::Torn),
            "never written"
        );
        writer.write(&checkpoint(500));
        writer.write(&checkpoint(900));
        assert_eq!(read(&path, 1_000, u64::MAX), Ok(checkpoint(900)));
        writer.remove().unwrap();
        assert_eq!(
            read(&path, 1_000, u64::MAX),
            Err(CheckpointRefused::Missing)
        );
    }

    #[test]
    fn stale_torn_foreign_and_non_finite_checkpoints_are_refused() {
        let path = temp_path("refused");
        let mut writer = CheckpointWriter::create(&path).unwrap();
        writer.write(&checkpoint(1_000_000_000));
        assert!(matches!(
            read(&path, 7_000_000_000, 5_000_000_000),
            Err(CheckpointRefused::Stale {
                age_ms: 6000,
                max_age_ms: 5000
            })
        ));
        // A writer killed in mid-write leaves the counter odd.
        writer.mapping.seq().fetch_add(1, Ordering::Relaxed);
        assert_eq!(
            read(&path, 1_000_000_000, u64::MAX),
            Err(CheckpointRefused::Torn)
        );
        let mut bad = checkpoint(1_000_000_000);
        bad.sigma[3] = f64::NAN;
        writer.write(&bad);
        assert_eq!(
            read(&path, 1_000_000_000, u64::MAX),
            Err(CheckpointRefused::NonFinite)
        );
        drop(writer);
        std::fs::write(&path, vec![0u8; SIZE]).unwrap();
        assert_eq!(read(&path, 0, u64::MAX), Err(CheckpointRefused::Torn));
        std::fs::write(&path, b"short").unwrap();
        assert!(matches!(
            read(&path, 0, u64::MAX),
            Err(CheckpointRefused::Unreadable(_))
        ));
        std::fs::remove_file(&path).unwrap();
    }
}
