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

    /// True when `flag` (one of [`status`]) is set.
    pub const fn has(&self, flag: u16) -> bool {
        self.status & flag != 0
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
    pub const ESTIMATOR: u16 = 20;
    pub const CONTROL: u16 = 30;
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
