//! Knowing that a terminal has input without asking the terminal.
//!
//! On Linux a tty's `poll(2)` that finds no input buffered, and a `read(2)` that finds none,
//! both first wait for the tty's receive work to finish (`n_tty_poll` and `n_tty_read` call
//! `tty_buffer_flush_work`). That work (`flush_to_ldisc`) runs in a kworker of the unbound
//! workqueue, at normal priority. A SCHED_FIFO loop that polls or reads its port every cycle
//! therefore waits, now and then, behind whatever normal-priority load shares the kworker's
//! CPU: a priority inversion. Traced on this stack (`perf record -e sched:sched_switch -g`,
//! docs/faults.md): the mass-shifter servo blocked in `__flush_work` under `n_tty_poll`, and
//! the simulator's 1 kHz plant loop under `n_tty_read` for up to 1.3 ms.
//!
//! [`EdgeReadiness`] learns of new input from the tty's wake-up alone: an edge-triggered epoll
//! instance holding the one descriptor. Its wait list entry is queued by the kworker's wake-up
//! after it delivered bytes, so a loop that asks it (`epoll_wait` with no time-out, which
//! touches no tty code while nothing was queued) and reads only when input arrived never
//! enters the tty's flush with nothing to read. A hang-up (the other end closed) is reported
//! the same way. The one case that still reaches the flush is a wake-up whose bytes an earlier
//! read already took (bytes that arrived between the check and the read); it then costs what
//! the plain poll cost every cycle.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// Input and hang-up of one descriptor, from an edge-triggered epoll instance.
#[derive(Debug)]
pub struct EdgeReadiness {
    epoll: OwnedFd,
    readable: bool,
    hung_up: bool,
}

impl EdgeReadiness {
    /// Watches `fd` (which must stay open as long as this watches it). Input already waiting
    /// counts as arrived.
    pub fn new(fd: RawFd) -> io::Result<Self> {
        // SAFETY: plain epoll calls; the new descriptor is owned at once.
        let epoll = unsafe {
            let raw = libc::epoll_create1(libc::EPOLL_CLOEXEC);
            if raw < 0 {
                return Err(io::Error::last_os_error());
            }
            OwnedFd::from_raw_fd(raw)
        };
        let mut event = libc::epoll_event {
            events: (libc::EPOLLIN | libc::EPOLLRDHUP | libc::EPOLLET) as u32,
            u64: 0,
        };
        // SAFETY: a valid epoll descriptor, a caller's open descriptor, a valid event.
        let rc = unsafe { libc::epoll_ctl(epoll.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut event) };
        if rc < 0 {
            return Err(io::Error::last_os_error());
        }
        let mut readiness = Self {
            epoll,
            readable: false,
            hung_up: false,
        };
        readiness.refresh();
        Ok(readiness)
    }

    /// Takes what the descriptor's wake-ups reported since the last call, without waiting.
    pub fn refresh(&mut self) {
        let mut event = libc::epoll_event { events: 0, u64: 0 };
        // SAFETY: room for one event, no time-out.
        let n = unsafe { libc::epoll_wait(self.epoll.as_raw_fd(), &mut event, 1, 0) };
        if n > 0 {
            let events = event.events;
            if events & libc::EPOLLIN as u32 != 0 {
                self.readable = true;
            }
            if events & (libc::EPOLLHUP | libc::EPOLLRDHUP | libc::EPOLLERR) as u32 != 0 {
                self.hung_up = true;
            }
        }
        // n < 0 (EINTR): nothing learnt this time; the edge stays queued for the next call.
    }

    /// Input arrived and was not all read yet.
    pub fn readable(&self) -> bool {
        self.readable
    }

    /// The other end hung up (or the descriptor is in error) since [`rearm`](Self::rearm).
    pub fn hung_up(&self) -> bool {
        self.hung_up
    }

    /// A read took everything that was waiting (it returned less than asked for, or nothing):
    /// the next input is announced by its own wake-up.
    pub fn drained(&mut self) {
        self.readable = false;
    }

    /// Reads `fd` (the watched descriptor) into `buffer` if input arrived: `None` when nothing
    /// did (no system call on `fd`), else what `read(2)` returned. A short read, and an error
    /// other than EINTR, mark the input [`drained`](Self::drained); a full one leaves it readable, since more
    /// may wait with no new edge to say so.
    pub fn read(&mut self, fd: RawFd, buffer: &mut [u8]) -> Option<isize> {
        self.refresh();
        if !self.readable {
            return None;
        }
        // SAFETY: reads at most `buffer.len()` bytes into `buffer`, from a descriptor the
        // caller keeps open while this watches it.
        let n = unsafe { libc::read(fd, buffer.as_mut_ptr().cast(), buffer.len()) };
        let drained = if n < 0 {
            // EAGAIN: nothing after all; any other error but EINTR ends the reading too.
            io::Error::last_os_error().kind() != io::ErrorKind::Interrupted
        } else {
            (n as usize) < buffer.len()
        };
        if drained {
            self.drained();
        }
        Some(n)
    }

    /// Forgets a reported hang-up (the other end is back) and whatever was queued before.
    pub fn rearm(&mut self) {
        self.refresh();
        self.hung_up = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pipe() -> (OwnedFd, OwnedFd) {
        let mut fds = [0; 2];
        // SAFETY: room for two descriptors; both owned at once.
        unsafe {
            assert_eq!(libc::pipe2(fds.as_mut_ptr(), libc::O_NONBLOCK), 0);
            (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1]))
        }
    }

    fn write(fd: &OwnedFd, bytes: &[u8]) {
        // SAFETY: a live buffer to an open descriptor.
        let n = unsafe { libc::write(fd.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
        assert_eq!(n, bytes.len() as isize);
    }

    fn read(fd: &OwnedFd, buffer: &mut [u8]) -> isize {
        // SAFETY: a live buffer from an open descriptor.
        unsafe { libc::read(fd.as_raw_fd(), buffer.as_mut_ptr().cast(), buffer.len()) }
    }

    #[test]
    fn each_arrival_is_reported_once_and_a_hang_up_stays_reported() {
        let (reader, writer) = pipe();
        write(&writer, b"early");
        let mut readiness = EdgeReadiness::new(reader.as_raw_fd()).unwrap();
        assert!(readiness.readable(), "input waiting at the start counts");
        let mut buffer = [0u8; 3];
        assert_eq!(read(&reader, &mut buffer), 3);
        // A full read: more may wait, and no new edge will say so.
        readiness.refresh();
        assert!(readiness.readable());
        assert_eq!(read(&reader, &mut buffer), 2);
        readiness.drained();
        readiness.refresh();
        assert!(!readiness.readable(), "nothing new arrived");

        write(&writer, b"x");
        readiness.refresh();
        assert!(readiness.readable(), "a new arrival is reported");
        assert_eq!(read(&reader, &mut buffer), 1);
        readiness.drained();
        readiness.refresh();
        assert!(!readiness.readable());
        assert!(!readiness.hung_up());

        write(&writer, b"last");
        drop(writer);
        readiness.refresh();
        assert!(
            readiness.readable(),
            "bytes before the hang-up are still there"
        );
        assert!(readiness.hung_up());
        readiness.refresh();
        assert!(readiness.hung_up(), "a hang-up is kept until rearmed");
    }

    #[test]
    fn read_touches_the_descriptor_only_after_an_arrival() {
        let (reader, writer) = pipe();
        let mut readiness = EdgeReadiness::new(reader.as_raw_fd()).unwrap();
        let mut buffer = [0u8; 4];
        assert_eq!(readiness.read(reader.as_raw_fd(), &mut buffer), None);
        write(&writer, b"abcdef");
        assert_eq!(readiness.read(reader.as_raw_fd(), &mut buffer), Some(4));
        assert!(readiness.readable(), "a full read leaves the rest to read");
        assert_eq!(readiness.read(reader.as_raw_fd(), &mut buffer), Some(2));
        assert!(!readiness.readable(), "a short read drains");
        assert_eq!(readiness.read(reader.as_raw_fd(), &mut buffer), None);
    }
}
