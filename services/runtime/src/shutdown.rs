//! Graceful shutdown on SIGTERM and SIGINT.
//!
//! The handler only sets a flag and writes to an eventfd (both async-signal-safe), so a loop
//! sleeping in `ppoll` wakes at once and a loop in `clock_nanosleep` is interrupted.

use crate::error::RuntimeError;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static WAKE_FD: AtomicI32 = AtomicI32::new(-1);

extern "C" fn on_termination_signal(_signal: libc::c_int) {
    REQUESTED.store(true, Ordering::SeqCst);
    let fd = WAKE_FD.load(Ordering::SeqCst);
    if fd >= 0 {
        let one: u64 = 1;
        // SAFETY: write(2) is async-signal-safe; the buffer is a valid u64.
        unsafe { libc::write(fd, (&one as *const u64).cast(), 8) };
    }
}

/// The process's shutdown request: set by SIGTERM or SIGINT, or by [`Shutdown::request`].
#[derive(Debug, Clone, Copy)]
pub struct Shutdown {
    wake_fd: i32,
}

impl Shutdown {
    /// Installs the handlers (once per process; later calls return the same handle).
    pub fn install() -> Result<Self, RuntimeError> {
        let existing = WAKE_FD.load(Ordering::SeqCst);
        if existing >= 0 {
            return Ok(Self { wake_fd: existing });
        }
        // SAFETY: plain eventfd creation.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(RuntimeError::Signals(std::io::Error::last_os_error()));
        }
        WAKE_FD.store(fd, Ordering::SeqCst);
        for signal in [libc::SIGTERM, libc::SIGINT] {
            // SAFETY: a zeroed sigaction with a valid handler and an empty mask; no SA_RESTART,
            // so blocking calls return EINTR and the loop sees the request.
            unsafe {
                let mut action: libc::sigaction = core::mem::zeroed();
                action.sa_sigaction = on_termination_signal as *const () as usize;
                libc::sigemptyset(&mut action.sa_mask);
                if libc::sigaction(signal, &action, core::ptr::null_mut()) != 0 {
                    return Err(RuntimeError::Signals(std::io::Error::last_os_error()));
                }
            }
        }
        Ok(Self { wake_fd: fd })
    }

    /// True once a termination was requested.
    pub fn requested(&self) -> bool {
        REQUESTED.load(Ordering::SeqCst)
    }

    /// Requests shutdown from inside the process.
    pub fn request(&self) {
        on_termination_signal(0);
    }

    /// Readable once shutdown was requested; for waiters.
    pub fn wake_fd(&self) -> i32 {
        self.wake_fd
    }
}
