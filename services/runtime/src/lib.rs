//! What every service process of the AUV stack shares, so that no service writes it again:
//!
//! - [`bus`]: typed publishers and subscribers over the topic table of `ipc-types`, in a
//!   [`domain`] (`--domain NAME` → its own iceoryx2 prefix);
//! - [`service`]: the runner: periodic loops at absolute deadlines and data-triggered loops
//!   that sleep until their input arrives, with per-loop accounting ([`stats`]) published in
//!   `Health` at 10 Hz;
//! - [`rt`]: SCHED_FIFO, CPU affinity and mlockall, degrading gracefully when refused;
//! - [`shutdown`]: SIGTERM/SIGINT to a clean exit (ports closed, node dropped);
//! - [`state_file`]: a service's state in shared memory for the process that replaces it;
//! - [`stage`]: a flight service's algorithm as one cycle, and [`host`], the process that runs
//!   it on the bus;
//! - [`readiness`]: a terminal's input known from its wake-ups, so a real-time loop never waits
//!   in the tty's normal-priority receive work.

pub mod abort;
pub mod alloc;
pub mod arrival;
pub mod bus;
pub mod bus_service;
pub mod clock;
pub mod config;
pub mod config_probe;
pub mod counters;
pub mod domain;
pub mod error;
pub mod futex_event;
pub mod host;
pub mod limits;
pub mod logging;
pub mod params;
pub mod random;
pub mod readiness;
pub mod rt;
pub mod service;
pub mod shutdown;
pub mod stage;
pub mod state_file;
pub mod stats;
pub mod waiter;

pub use abort::{AbortLatch, Latch, Latchable, OverrideLatch};
pub use bus::{Bus, Publisher, Received, Subscriber};
pub use clock::monotonic_ns;
pub use domain::{DEFAULT_DOMAIN, Domain};
pub use error::{BusError, RuntimeError};
pub use service::{
    CommonArgs, CounterId, Cycle, INJECT_FAIL_AT_START, Input, IoWake, Service, Status,
};
