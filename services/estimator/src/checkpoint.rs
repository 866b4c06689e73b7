//! The estimator's checkpoint in shared memory: the filter state, written every cycle, for the
//! process that replaces this one after a crash or a hang.
//!
//! A restarted estimator that had to align again would need the vehicle at rest, which in
//! flight means surfacing and waiting for the swell to let it be still (a minute in the
//! simulator). With the checkpoint it resumes from its predecessor's last state instead, the
//! gap coasted with the filter's gap noise, and the aids pull it in.
//!
//! The file is `/dev/shm/auv-state-<domain>-estimator`, an [`auv_runtime::state_file`]: a
//! seqlocked record written with a few plain stores every cycle, refused when torn by a kill in
//! mid-write, removed by the estimator's clean exit, ignored when older than the configured
//! age. A checkpoint holding a non-finite value is refused too.

use crate::filter::{Checkpoint, InitialState};
use auv_runtime::state_file::{self, StateRecord, StateRefused, StateWriter};
use std::io;
use std::path::{Path, PathBuf};

/// The checkpoint as it lies in the file.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
pub struct CheckpointRecord {
    position_ned_m: [f64; 3],
    velocity_ned_mps: [f64; 3],
    attitude_wxyz: [f64; 4],
    gyro_bias_radps: [f64; 3],
    accel_bias_mps2: [f64; 3],
    sigma: [f64; 15],
}

// SAFETY: arrays of f64 only.
unsafe impl StateRecord for CheckpointRecord {
    const FORMAT: u64 = u64::from_le_bytes(*b"AUVNAV02");
}

/// The checkpoint's name among the state files.
pub const STATE_NAME: &str = "estimator";

/// The checkpoint path of `domain`.
pub fn path_for(domain: &str) -> PathBuf {
    state_file::path_for(domain, STATE_NAME)
}

/// The writer's side, held by the running estimator.
pub struct CheckpointWriter {
    file: StateWriter<CheckpointRecord>,
}

impl CheckpointWriter {
    /// Creates (or takes over) the checkpoint file at `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(Self {
            file: StateWriter::create(path)?,
        })
    }

    /// Writes `checkpoint`: plain stores, no system call, no allocation.
    pub fn write(&mut self, checkpoint: &Checkpoint) {
        self.file
            .write(checkpoint.state.stamp_ns, &CheckpointRecord::of(checkpoint));
    }

    /// Removes the file (the clean exit: there is nothing to resume from).
    pub fn remove(self) -> io::Result<()> {
        self.file.remove()
    }
}

/// Why a checkpoint was not taken.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CheckpointRefused {
    #[error(transparent)]
    File(#[from] StateRefused),
    #[error("holds non-finite values")]
    NonFinite,
}

impl CheckpointRefused {
    /// There was no checkpoint at all (a first start, or after a clean exit).
    pub fn is_missing(&self) -> bool {
        *self == Self::File(StateRefused::Missing)
    }
}

/// Reads the checkpoint at `path` if it is complete, of this format, finite and no older than
/// `max_age_ns` at `now_ns` (CLOCK_MONOTONIC).
pub fn read(path: &Path, now_ns: u64, max_age_ns: u64) -> Result<Checkpoint, CheckpointRefused> {
    let (stamp_ns, record) = state_file::read::<CheckpointRecord>(path, now_ns, max_age_ns)?;
    record.checkpoint(stamp_ns)
}

impl CheckpointRecord {
    /// The record of `checkpoint` (its stamp goes beside it, in the file's header).
    pub fn of(checkpoint: &Checkpoint) -> Self {
        let s = &checkpoint.state;
        Self {
            position_ned_m: s.position_ned_m,
            velocity_ned_mps: s.velocity_ned_mps,
            attitude_wxyz: s.attitude_wxyz,
            gyro_bias_radps: s.gyro_bias_radps,
            accel_bias_mps2: s.accel_bias_mps2,
            sigma: checkpoint.sigma,
        }
    }

    /// The checkpoint it holds, stamped `stamp_ns`, unless a value is not finite.
    pub fn checkpoint(&self, stamp_ns: u64) -> Result<Checkpoint, CheckpointRefused> {
        let values = self
            .position_ned_m
            .iter()
            .chain(&self.velocity_ned_mps)
            .chain(&self.attitude_wxyz)
            .chain(&self.gyro_bias_radps)
            .chain(&self.accel_bias_mps2)
            .chain(&self.sigma);
        if !values.clone().all(|v| v.is_finite()) {
            return Err(CheckpointRefused::NonFinite);
        }
        Ok(Checkpoint {
            state: InitialState {
                stamp_ns,
                position_ned_m: self.position_ned_m,
                velocity_ned_mps: self.velocity_ned_mps,
                attitude_wxyz: self.attitude_wxyz,
                gyro_bias_radps: self.gyro_bias_radps,
                accel_bias_mps2: self.accel_bias_mps2,
            },
            sigma: self.sigma,
        })
    }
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
            Err(CheckpointRefused::File(StateRefused::Torn)),
            "never written"
        );
        writer.write(&checkpoint(500));
        writer.write(&checkpoint(900));
        assert_eq!(read(&path, 1_000, u64::MAX), Ok(checkpoint(900)));
        writer.remove().unwrap();
        assert!(read(&path, 1_000, u64::MAX).unwrap_err().is_missing());
    }

    #[test]
    fn stale_and_non_finite_checkpoints_are_refused() {
        // Torn, foreign and misshapen files: `auv_runtime::state_file`'s tests.
        let path = temp_path("refused");
        let mut writer = CheckpointWriter::create(&path).unwrap();
        writer.write(&checkpoint(1_000_000_000));
        assert_eq!(
            read(&path, 7_000_000_000, 5_000_000_000),
            Err(CheckpointRefused::File(StateRefused::Stale {
                age_ms: 6000,
                max_age_ms: 5000
            }))
        );
        let mut bad = checkpoint(1_000_000_000);
        bad.sigma[3] = f64::NAN;
        writer.write(&bad);
        assert_eq!(
            read(&path, 1_000_000_000, u64::MAX),
            Err(CheckpointRefused::NonFinite)
        );
        writer.remove().unwrap();
    }
}
