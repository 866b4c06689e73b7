//! Pseudo-terminals that stand in for the devices' serial ports.
//!
//! The simulator holds the master side; a driver opens the slave (`/dev/pts/N`, linked from a
//! stable path such as `DIR/imu`) exactly as it would open `/dev/ttyUSB0`. The slave is put in
//! raw mode at creation (no echo, no line discipline), so binary protocols pass untouched.
//!
//! While no driver has the slave open the master reports a hang-up; writes are then skipped,
//! like a device talking to an unplugged cable, so a driver that connects later does not read a
//! backlog of stale frames.
//!
//! The simulator's 1 kHz plant loop services every pty each cycle, so it asks the tty nothing
//! that could wait on the tty's normal-priority receive work (`auv_runtime::readiness`): input
//! and the driver's hang-up come from an edge-triggered epoll, and the master is polled only
//! while no driver is connected, when no receive work can be in flight.

use auv_runtime::readiness::EdgeReadiness;
use std::cell::{Cell, RefCell};
use std::ffi::CStr;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};

/// The master side of one pseudo-terminal.
#[derive(Debug)]
pub struct Pty {
    master: OwnedFd,
    slave_path: PathBuf,
    link: Option<PathBuf>,
    /// The driver's input and hang-up, from the master's wake-ups.
    readiness: RefCell<EdgeReadiness>,
    /// A driver had the slave open at the last look.
    connected: Cell<bool>,
}

fn check(rc: libc::c_int) -> io::Result<libc::c_int> {
    if rc < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(rc)
    }
}

impl Pty {
    /// Opens a new pty and, when `link` is given, makes `link` a symbolic link to its slave
    /// (replacing whatever was there).
    pub fn open(link: Option<&Path>) -> io::Result<Self> {
        // SAFETY: plain libc calls on a descriptor we own; ptsname_r writes into our buffer.
        let (master, slave_path) = unsafe {
            let fd = check(libc::posix_openpt(
                libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK | libc::O_CLOEXEC,
            ))?;
            let master = OwnedFd::from_raw_fd(fd);
            check(libc::grantpt(fd))?;
            check(libc::unlockpt(fd))?;
            let mut name = [0 as libc::c_char; 128];
            if libc::ptsname_r(fd, name.as_mut_ptr(), name.len()) != 0 {
                return Err(io::Error::last_os_error());
            }
            let path = CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned();
            (master, PathBuf::from(path))
        };
        set_slave_raw(&slave_path)?;
        let link = match link {
            Some(link) => {
                match std::fs::remove_file(link) {
                    Ok(()) => {}
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(e) => return Err(e),
                }
                std::os::unix::fs::symlink(&slave_path, link)?;
                Some(link.to_owned())
            }
            None => None,
        };
        let readiness = RefCell::new(EdgeReadiness::new(master.as_raw_fd())?);
        Ok(Self {
            master,
            slave_path,
            link,
            readiness,
            connected: Cell::new(false),
        })
    }

    /// The slave device (`/dev/pts/N`).
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// The stable link to the slave, if one was made.
    pub fn link(&self) -> Option<&Path> {
        self.link.as_deref()
    }

    /// True while some process has the slave open.
    ///
    /// While connected, the driver's hang-up is an edge of the master's readiness; while not,
    /// a plain `poll(2)` of the master tells when one connects (with nobody on the slave side
    /// no receive work is in flight, so the tty's poll has nothing to wait for).
    pub fn connected(&self) -> bool {
        let mut readiness = self.readiness.borrow_mut();
        if self.connected.get() {
            readiness.refresh();
            if readiness.hung_up() {
                self.connected.set(false);
            }
        } else if !master_hung_up(self.master.as_raw_fd()) {
            readiness.rearm();
            self.connected.set(true);
        }
        self.connected.get()
    }

    /// Writes what the device sends. Returns the bytes written: 0 when nobody is connected,
    /// fewer than given when the driver does not keep up (the rest is dropped, as a UART
    /// overrun would).
    pub fn write(&self, bytes: &[u8]) -> usize {
        if bytes.is_empty() || !self.connected() {
            return 0;
        }
        // SAFETY: writes from a valid buffer to our master descriptor.
        let rc =
            unsafe { libc::write(self.master.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
        rc.max(0) as usize
    }

    /// Reads what the driver sent, without blocking. Returns 0 when nothing is waiting. The
    /// master is read only when its wake-ups said the driver sent something.
    pub fn read(&self, buffer: &mut [u8]) -> usize {
        let read = self
            .readiness
            .borrow_mut()
            .read(self.master.as_raw_fd(), buffer);
        // EAGAIN (nothing waiting) and EIO (no slave open) both mean: nothing to read.
        read.map_or(0, |rc| rc.max(0) as usize)
    }

    /// The master descriptor, for poll().
    pub fn master_fd(&self) -> i32 {
        self.master.as_raw_fd()
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        if let Some(link) = &self.link {
            let _ = std::fs::remove_file(link);
        }
    }
}

/// The master reports a hang-up: no process has the slave open.
fn master_hung_up(master: i32) -> bool {
    let mut poll = libc::pollfd {
        fd: master,
        events: libc::POLLOUT,
        revents: 0,
    };
    // SAFETY: one valid pollfd, zero timeout.
    let rc = unsafe { libc::poll(&mut poll, 1, 0) };
    rc < 0 || poll.revents & libc::POLLHUP != 0
}

/// Opens the slave once to put it in raw mode; the setting stays with the pty.
fn set_slave_raw(path: &Path) -> io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let slave = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)?;
    // SAFETY: termios calls on a descriptor we just opened.
    unsafe {
        let mut termios: libc::termios = core::mem::zeroed();
        check(libc::tcgetattr(slave.as_raw_fd(), &mut termios))?;
        libc::cfmakeraw(&mut termios);
        check(libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &termios))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};
    use std::os::unix::fs::OpenOptionsExt;

    #[test]
    fn bytes_pass_both_ways_raw_and_nothing_is_queued_while_disconnected() {
        let dir = std::env::temp_dir().join(format!("pty-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("imu");
        let pty = Pty::open(Some(&link)).unwrap();
        assert_eq!(std::fs::read_link(&link).unwrap(), pty.slave_path());
        assert!(!pty.connected());
        assert_eq!(pty.write(b"stale"), 0, "nobody is connected");

        let mut slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(&link)
            .unwrap();
        assert!(pty.connected());
        // Binary, including bytes a cooked terminal would eat (CR, ^C, ^D, XON/XOFF).
        let frame = [0xFA, 0xFF, 0x0D, 0x03, 0x04, 0x11, 0x13, 0x0A, 0x00];
        assert_eq!(pty.write(&frame), frame.len());
        let mut got = [0u8; 9];
        slave.read_exact(&mut got).unwrap();
        assert_eq!(got, frame);
        slave.write_all(b"\x7f\x7f\r\n").unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut buffer = [0u8; 16];
        assert_eq!(pty.read(&mut buffer), 4);
        assert_eq!(&buffer[..4], b"\x7f\x7f\r\n");
        drop(slave);
        assert!(!pty.connected());
        drop(pty);
        assert!(!link.exists(), "the link goes with the pty");
        let _ = std::fs::remove_dir(&dir);
    }
}
