//! Ctrl-C and SIGTERM: a run stops at the next check, inside or between its measurements, its
//! child processes are stopped by their guards on the way out, nothing is written, and the
//! process exits with status 130.
//!
//! The handlers are the runtime's ([`auv_runtime::shutdown`]), installed before the first case.
//! They have to be: `loop` runs the runtime's own loop in this process, and the runtime takes
//! the termination signals so that its loop ends cleanly. Without these checks a signal during
//! `loop` only ended every later block of the runtime's loop at once, and the run went on for
//! minutes and wrote rows of a handful of samples; a signal before `loop` killed the bench and
//! left its peer processes spinning.

use auv_runtime::shutdown::Shutdown;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

static HANDLE: OnceLock<Shutdown> = OnceLock::new();

/// Takes SIGTERM and SIGINT from here on (for the measuring process, not for its peers, which
/// install their own handlers or keep the default action).
pub fn install() -> anyhow::Result<()> {
    let shutdown = Shutdown::install()?;
    let _ = HANDLE.set(shutdown);
    Ok(())
}

/// The handle, once [`install`] ran: a receive loop that takes one stops on the request.
pub fn handle() -> Option<&'static Shutdown> {
    HANDLE.get()
}

/// True once a termination signal arrived (only after [`install`]).
pub fn requested() -> bool {
    HANDLE.get().is_some_and(Shutdown::requested)
}

/// The run was interrupted by a termination signal.
#[derive(Debug)]
pub struct Interrupted;

impl core::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("interrupted by a termination signal (Ctrl-C or SIGTERM): the run stopped and wrote nothing")
    }
}

impl std::error::Error for Interrupted {}

/// `Err(Interrupted)` once a termination signal arrived.
pub fn check() -> Result<(), Interrupted> {
    if requested() {
        Err(Interrupted)
    } else {
        Ok(())
    }
}

/// Sleeps `duration`, looking for a termination signal every 50 ms.
pub fn sleep(duration: Duration) -> Result<(), Interrupted> {
    let until = Instant::now() + duration;
    loop {
        check()?;
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(());
        }
        std::thread::sleep(left.min(Duration::from_millis(50)));
    }
}
