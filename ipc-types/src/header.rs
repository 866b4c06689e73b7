//! The header every message on the bus starts with.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Common header of every bus message.
///
/// Times are CLOCK_MONOTONIC nanoseconds, comparable across processes on one machine.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct Header {
    /// Per-publisher sequence number, starting at 1; set by the runtime on publish. A gap means
    /// samples were lost (or the subscriber's buffer overflowed).
    pub seq: u64,
    /// When the content of this message was true at its source (a driver: the arrival of the
    /// frame's first byte; a filter: the time of the state it describes).
    pub stamp_ns: u64,
    /// The stamp of the oldest sensor sample this message depends on. `sent_ns - origin_ns` of an
    /// actuator command is the end-to-end latency of the chain behind it.
    pub origin_ns: u64,
    /// When the publisher handed the sample to the bus; set by the runtime on publish.
    pub sent_ns: u64,
    /// Which kind of source produced it; see [`source`].
    pub source: u16,
    /// Bit flags; see [`status`].
    pub status: u16,
    /// How long the publishing loop's cycle had run when this was sent: from the cycle's start
    /// (a data-triggered loop's: when it took its input sample) to `sent_ns`, saturating at
    /// `u32::MAX` (4.3 s); 0 when published outside a runtime loop's cycle. Set by the runtime
    /// on publish. With the input's `sent_ns` it splits a hop of a chain into waiting (input
    /// sent → cycle start) and working (cycle start → sent).
    #[serde(default)]
    pub cycle_elapsed_ns: u32,
}

impl Header {
    /// A header stamped at `stamp_ns` whose origin is the same instant (a raw sensor sample).
    pub const fn stamped(stamp_ns: u64, source: u16) -> Self {
        Self {
            seq: 0,
            stamp_ns,
            origin_ns: stamp_ns,
            sent_ns: 0,
            source,
            status: 0,
            cycle_elapsed_ns: 0,
        }
    }

    /// The age of this message at `now_ns`; `None` when it is stamped in the future (see
    /// [`age_ns`]).
    pub const fn age_ns(&self, now_ns: u64) -> Option<u64> {
        age_ns(self.stamp_ns, now_ns)
    }

    /// True when `flag` (one of [`status`]) is set.
    pub const fn has(&self, flag: u16) -> bool {
        self.status & flag != 0
    }
}

/// How far ahead of a consumer's clock a stamp may be and still count as now: the publisher
/// reads the clock after the consumer's cycle began, on the same machine, so a few
/// milliseconds at most. A stamp further ahead is not fresh but wrong (a frozen or corrupted
/// publisher's clock), and [`age_ns`] calls it stale.
pub const FUTURE_TOLERANCE_NS: u64 = 10_000_000;

/// The age of a sample stamped `stamp_ns` at `now_ns` (both CLOCK_MONOTONIC): `None` when the
/// stamp lies more than [`FUTURE_TOLERANCE_NS`] ahead of now (invalid, never fresh), 0 for a
/// stamp up to that far ahead. Every age check of the stack goes through this or [`is_fresh`].
pub const fn age_ns(stamp_ns: u64, now_ns: u64) -> Option<u64> {
    if stamp_ns > now_ns {
        if stamp_ns - now_ns > FUTURE_TOLERANCE_NS {
            None
        } else {
            Some(0)
        }
    } else {
        Some(now_ns - stamp_ns)
    }
}

/// True when a sample stamped `stamp_ns` is at most `max_age_ns` old at `now_ns` and not
/// stamped in the future (beyond [`FUTURE_TOLERANCE_NS`]).
pub const fn is_fresh(stamp_ns: u64, now_ns: u64, max_age_ns: u64) -> bool {
    match age_ns(stamp_ns, now_ns) {
        Some(age) => age <= max_age_ns,
        None => false,
    }
}

/// Values of [`Header::source`].
pub mod source {
    pub const UNKNOWN: u16 = 0;
    pub const SIMULATOR: u16 = 1;
    pub const IMU: u16 = 10;
    pub const DVL: u16 = 11;
    pub const GPS: u16 = 12;
    pub const DEPTH: u16 = 13;
    pub const SONAR: u16 = 14;
    pub const HULL: u16 = 15;
    pub const ESTIMATOR: u16 = 20;
    pub const CONTROL: u16 = 30;
    pub const SAFETY: u16 = 35;
    pub const MASS_SHIFTER: u16 = 40;
    pub const ACTUATORS: u16 = 41;
    pub const LAUNCHER: u16 = 50;
    pub const TOOL: u16 = 60;
    pub const FIXTURE: u16 = 90;
}

/// Bits of [`Header::status`].
pub mod status {
    /// The content is valid and may be used.
    pub const VALID: u16 = 1 << 0;
    /// The source is running degraded (error rate or silence over its limit).
    pub const DEGRADED: u16 = 1 << 1;
    /// Something this message was computed from was older than its max age.
    pub const STALE_INPUT: u16 = 1 << 2;
    /// Produced against the simulated vehicle, not real hardware.
    pub const SIMULATED: u16 = 1 << 3;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stamp_from_the_future_is_stale_not_fresh() {
        let now = 1_000_000_000_000;
        assert_eq!(age_ns(now - 5, now), Some(5));
        assert_eq!(age_ns(now + 1_000, now), Some(0));
        assert_eq!(age_ns(now + FUTURE_TOLERANCE_NS, now), Some(0));
        assert_eq!(age_ns(now + FUTURE_TOLERANCE_NS + 1, now), None);
        assert!(is_fresh(now - 50, now, 100));
        assert!(!is_fresh(now - 150, now, 100));
        // Frozen navigation stamped an hour ahead: never fresh, whatever the max age.
        assert!(!is_fresh(now + 3_600_000_000_000, now, u64::MAX));
        assert!(is_fresh(0, 5, u64::MAX));
    }
}
