//! Child processes: spawn with the launcher's conventions, watch through a pidfd, kill, reap.
//!
//! Nothing here waits on a child without a bound: [`ChildProcess::kill`] only signals, and
//! [`ChildProcess::try_ended`] reaps with `WNOHANG`, so a process that SIGKILL cannot end at
//! once (uninterruptible sleep) never stops the supervisor's loop.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

/// A running child.
#[derive(Debug)]
pub struct ChildProcess {
    child: Child,
    /// Readable when the child exits (Linux ≥ 5.3); `None` where pidfds are missing, and then
    /// the supervisor's 20 ms tick sees the exit.
    pidfd: Option<OwnedFd>,
    /// Test seam: until this time (CLOCK_MONOTONIC ns) the child counts as not yet dead, as a
    /// process in uninterruptible sleep that SIGKILL cannot end at once; 0: no hold.
    reap_held_until_ns: u64,
}

/// How long [`ChildProcess::stop`] waits for a child after its SIGKILL before leaving it
/// unreaped (it then stays a zombie until the launcher exits, and init reaps it).
pub const KILL_REAP_NS: u64 = 1_000_000_000;

/// The longest single wait of [`ChildProcess::reap_within`].
const REAP_POLL_NS: u64 = 50_000_000;

/// What [`ChildProcess::stop`] got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped {
    /// How it ended; `None`: not reaped even [`KILL_REAP_NS`] after its SIGKILL.
    pub ended: Option<Ended>,
    /// SIGTERM was not enough.
    pub killed: bool,
}

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ended {
    pub code: Option<i32>,
    pub signal: Option<i32>,
}

impl Ended {
    fn from_status(status: ExitStatus) -> Self {
        Self {
            code: status.code(),
            signal: status.signal(),
        }
    }

    /// A clean exit (code 0).
    pub fn clean(&self) -> bool {
        self.code == Some(0)
    }
}

impl core::fmt::Display for Ended {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match (self.code, self.signal) {
            (Some(code), _) => write!(f, "exit code {code}"),
            (None, Some(signal)) => write!(f, "signal {signal} ({})", signal_name(signal)),
            (None, None) => write!(f, "unknown end"),
        }
    }
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGINT => "SIGINT",
        _ => "other",
    }
}

/// Finds `binary`: a path (with a `/`) as given; else next to the running `auv`; else on PATH.
pub fn resolve_binary(binary: &str) -> Result<PathBuf, String> {
    if binary.contains('/') {
        let path = PathBuf::from(binary);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(format!("{binary}: no such file"))
        };
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        let candidate = dir.join(binary);
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    if let Some(paths) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&paths) {
            let candidate = dir.join(binary);
            if candidate.is_file() {
                return Ok(candidate);
            }
        }
    }
    Err(format!(
        "`{binary}` is neither next to this `auv` nor on PATH (build the workspace: cargo build --workspace)"
    ))
}

impl ChildProcess {
    /// Starts `program` with `args`, in its own process group (so a Ctrl-C in the terminal
    /// reaches only the launcher, which stops the children in order), and with SIGTERM as its
    /// parent-death signal (so a killed launcher does not leave its stack running).
    pub fn spawn(program: &Path, args: &[String], env: &[(&str, &str)]) -> std::io::Result<Self> {
        let launcher_pid = std::process::id() as libc::pid_t;
        let mut command = Command::new(program);
        command
            .args(args)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .process_group(0);
        // SAFETY: only async-signal-safe calls (prctl, getppid, _exit) between fork and exec.
        unsafe {
            command.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                if libc::getppid() != launcher_pid {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let child = command.spawn()?;
        // SAFETY: pidfd_open on our own child's pid; a negative result means no pidfd.
        let raw = unsafe { libc::syscall(libc::SYS_pidfd_open, child.id() as libc::pid_t, 0) };
        let pidfd = (raw >= 0).then(|| {
            // SAFETY: the kernel just returned this descriptor to us.
            unsafe { OwnedFd::from_raw_fd(raw as i32) }
        });
        Ok(Self {
            child,
            pidfd,
            reap_held_until_ns: 0,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The descriptor that becomes readable when the child exits.
    pub fn exit_fd(&self) -> Option<i32> {
        self.pidfd.as_ref().map(|fd| fd.as_raw_fd())
    }

    /// Test seam: the child is not reaped before `until_ns` (CLOCK_MONOTONIC), whatever it
    /// does, as if SIGKILL found it in uninterruptible sleep.
    #[doc(hidden)]
    pub fn hold_reap_until(&mut self, until_ns: u64) {
        self.reap_held_until_ns = until_ns;
    }

    /// Reaps the child if it has exited.
    pub fn try_ended(&mut self) -> Option<Ended> {
        if auv_runtime::monotonic_ns() < self.reap_held_until_ns {
            return None;
        }
        match self.child.try_wait() {
            Ok(Some(status)) => Some(Ended::from_status(status)),
            Ok(None) => None,
            // ECHILD: already reaped elsewhere; treat as ended.
            Err(_) => Some(Ended {
                code: None,
                signal: None,
            }),
        }
    }

    /// Sends `signal` to the child.
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own, not yet reaped, child.
        unsafe { libc::kill(self.child.id() as libc::pid_t, signal) };
    }

    /// SIGKILL, without waiting: the caller reaps it later with [`Self::try_ended`]. A
    /// process in uninterruptible sleep (a USB-serial close draining its output) ends only when
    /// the kernel lets it, and a wait for it would stop whoever waits.
    pub fn kill(&self) {
        self.signal(libc::SIGKILL);
    }

    /// Polls [`Self::try_ended`] until the child is reaped or `timeout_ns` has passed, waking
    /// on its pidfd; `None`: still not reaped.
    pub fn reap_within(&mut self, timeout_ns: u64) -> Option<Ended> {
        let deadline = auv_runtime::monotonic_ns().saturating_add(timeout_ns);
        loop {
            if let Some(ended) = self.try_ended() {
                return Some(ended);
            }
            let now = auv_runtime::monotonic_ns();
            if now >= deadline {
                return None;
            }
            let slice_ns = (deadline - now).min(REAP_POLL_NS);
            let readable = match self.exit_fd() {
                Some(fd) => auv_runtime::waiter::wait_readable(&[fd], slice_ns).unwrap_or(0) != 0,
                None => {
                    std::thread::sleep(std::time::Duration::from_nanos(slice_ns.min(5_000_000)));
                    false
                }
            };
            if readable {
                // Exited, yet perhaps not reapable at once (traced, or held back in a test):
                // the pidfd stays readable, so do not spin on it.
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        }
    }

    /// SIGTERM, wait up to `grace_ns` for the exit, then SIGKILL and wait up to
    /// [`KILL_REAP_NS`] more: never longer, even for a child that SIGKILL cannot end at once.
    pub fn stop(&mut self, grace_ns: u64) -> Stopped {
        if let Some(ended) = self.try_ended() {
            return Stopped {
                ended: Some(ended),
                killed: false,
            };
        }
        self.signal(libc::SIGTERM);
        if let Some(ended) = self.reap_within(grace_ns) {
            return Stopped {
                ended: Some(ended),
                killed: false,
            };
        }
        self.kill();
        Stopped {
            ended: self.reap_within(KILL_REAP_NS),
            killed: true,
        }
    }
}
