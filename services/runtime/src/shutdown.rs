//! Graceful shutdown on SIGTERM and SIGINT.
//!
//! The handler only sets a flag and writes to an eventfd (both async-signal-safe), so a loop
//! sleeping in `ppoll` wakes at once and a loop in `clock_nanosleep` or in a bus wait
//! (`FUTEX_WAIT`) is interrupted.
//!
//! The kernel hands a signal sent to the process to any one of its threads that does not block
//! it. Helper threads are started with [`spawn_helper`], which blocks SIGTERM and SIGINT in
//! them, so the signal always reaches the service's loop thread and cuts its wait short.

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

/// Spawns a helper thread (a file saver, say) with SIGTERM and SIGINT blocked from its first
/// instruction: the mask is set in the calling thread around the spawn, which the new thread
/// inherits, and the caller's own mask is restored before returning. A termination signal sent
/// to the process then goes to a thread that takes it, the service's loop, whose wait it
/// interrupts, instead of to the helper, where the loop would see it only when its wait timed
/// out.
pub fn spawn_helper<F, T>(
    builder: std::thread::Builder,
    body: F,
) -> std::io::Result<std::thread::JoinHandle<T>>
where
    F: FnOnce() -> T + Send + 'static,
    T: Send + 'static,
{
    // SAFETY: sigset_t is plain data, initialised by sigemptyset before use; pthread_sigmask
    // with valid pointers only changes the calling thread's mask, restored below.
    unsafe {
        let mut termination: libc::sigset_t = core::mem::zeroed();
        libc::sigemptyset(&mut termination);
        libc::sigaddset(&mut termination, libc::SIGTERM);
        libc::sigaddset(&mut termination, libc::SIGINT);
        let mut previous: libc::sigset_t = core::mem::zeroed();
        libc::pthread_sigmask(libc::SIG_BLOCK, &termination, &mut previous);
        let spawned = builder.spawn(body);
        libc::pthread_sigmask(libc::SIG_SETMASK, &previous, core::ptr::null_mut());
        spawned
    }
}

/// The calling thread's blocked signals, from `/proc/thread-self/status` (`SigBlk`, a hex mask
/// with bit `n - 1` for signal `n`); for tests.
#[doc(hidden)]
pub fn blocked_signals_of_this_thread() -> std::io::Result<u64> {
    blocked_signals_in(&std::fs::read_to_string("/proc/thread-self/status")?)
}

/// `SigBlk` of a `/proc/<pid>/task/<tid>/status` text.
#[doc(hidden)]
pub fn blocked_signals_in(status: &str) -> std::io::Result<u64> {
    status
        .lines()
        .find_map(|line| line.strip_prefix("SigBlk:"))
        .and_then(|mask| u64::from_str_radix(mask.trim(), 16).ok())
        .ok_or_else(|| std::io::Error::other("no SigBlk line in the thread's status"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bit(signal: libc::c_int) -> u64 {
        1 << (signal - 1)
    }

    #[test]
    fn a_helper_blocks_the_termination_signals_and_its_parent_keeps_its_mask() {
        let before = blocked_signals_of_this_thread().unwrap();
        let helper = spawn_helper(std::thread::Builder::new(), blocked_signals_of_this_thread)
            .unwrap()
            .join()
            .unwrap()
            .unwrap();
        assert_eq!(
            helper & bit(libc::SIGTERM),
            bit(libc::SIGTERM),
            "{helper:x}"
        );
        assert_eq!(helper & bit(libc::SIGINT), bit(libc::SIGINT), "{helper:x}");
        // Nothing else added, and the spawning thread's mask is as it was.
        assert_eq!(helper & !(bit(libc::SIGTERM) | bit(libc::SIGINT)), before);
        assert_eq!(blocked_signals_of_this_thread().unwrap(), before);
        assert_eq!(
            before & bit(libc::SIGTERM),
            0,
            "the test thread itself takes SIGTERM"
        );
    }
}
