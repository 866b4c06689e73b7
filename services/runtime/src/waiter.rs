//! Waiting on file descriptors without allocating.
//!
//! iceoryx2's `WaitSet` (0.10) allocates two vectors on every wake-up, which a hot loop must not
//! do; the data-triggered loop waits on the listeners' file descriptors with `ppoll` over a fixed
//! array instead (measured in the runtime's allocation test).

use std::io;

/// The most descriptors one wait can watch.
pub const MAX_FDS: usize = 8;

/// Waits until one of `fds` is readable or `timeout_ns` passes. Returns a bit mask of the ready
/// descriptors by index (0 on time-out or when a signal cut the wait short).
pub fn wait_readable(fds: &[i32], timeout_ns: u64) -> io::Result<u32> {
    let count = fds.len().min(MAX_FDS);
    let mut polled = [libc::pollfd {
        fd: -1,
        events: 0,
        revents: 0,
    }; MAX_FDS];
    for (slot, &fd) in polled.iter_mut().zip(&fds[..count]) {
        slot.fd = fd;
        slot.events = libc::POLLIN;
    }
    let timeout = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `polled` holds `count` initialised pollfds; the timespec is valid; a null
    // sigmask keeps the current mask.
    let rc = unsafe {
        libc::ppoll(
            polled.as_mut_ptr(),
            count as libc::nfds_t,
            &timeout,
            core::ptr::null(),
        )
    };
    if rc < 0 {
        let err = io::Error::last_os_error();
        if err.kind() == io::ErrorKind::Interrupted {
            return Ok(0);
        }
        return Err(err);
    }
    let mut mask = 0u32;
    for (index, slot) in polled[..count].iter().enumerate() {
        if slot.revents & (libc::POLLIN | libc::POLLHUP | libc::POLLERR) != 0 {
            mask |= 1 << index;
        }
    }
    Ok(mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_the_readable_descriptor_and_times_out_otherwise() {
        let mut pipe = [0i32; 2];
        // SAFETY: `pipe` has room for the two descriptors.
        assert_eq!(unsafe { libc::pipe(pipe.as_mut_ptr()) }, 0);
        assert_eq!(wait_readable(&[pipe[0]], 1_000_000).unwrap(), 0);
        // SAFETY: writes one byte from a valid buffer to the pipe's write end.
        assert_eq!(unsafe { libc::write(pipe[1], b"x".as_ptr().cast(), 1) }, 1);
        let other = pipe[1];
        assert_eq!(
            wait_readable(&[other, pipe[0]], 1_000_000_000).unwrap(),
            0b10
        );
        // SAFETY: closing descriptors this test opened.
        unsafe {
            libc::close(pipe[0]);
            libc::close(pipe[1]);
        }
    }
}
