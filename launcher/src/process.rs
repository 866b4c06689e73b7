//! Child processes: spawn with the launcher's conventions, watch through a pidfd, kill, reap.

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
        Ok(Self { child, pidfd })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The descriptor that becomes readable when the child exits.
    pub fn exit_fd(&self) -> Option<i32> {
        self.pidfd.as_ref().map(|fd| fd.as_raw_fd())
    }

    /// Reaps the child if it has exited.
    pub fn try_ended(&mut self) -> Option<Ended> {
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

    /// SIGKILL and reap.
    pub fn kill_and_reap(&mut self) -> Ended {
        self.signal(libc::SIGKILL);
        match self.child.wait() {
            Ok(status) => Ended::from_status(status),
            Err(_) => Ended {
                code: None,
                signal: Some(libc::SIGKILL),
            },
        }
    }

    /// SIGTERM, wait up to `grace_ns` for the exit, then SIGKILL. Returns how it ended and
    /// whether SIGKILL was needed.
    pub fn stop(&mut self, grace_ns: u64) -> (Ended, bool) {
        if let Some(ended) = self.try_ended() {
            return (ended, false);
        }
        self.signal(libc::SIGTERM);
        let deadline = auv_runtime::monotonic_ns() + grace_ns;
        loop {
            if let Some(ended) = self.try_ended() {
                return (ended, false);
            }
            let now = auv_runtime::monotonic_ns();
            if now >= deadline {
                return (self.kill_and_reap(), true);
            }
            match self.exit_fd() {
                Some(fd) => {
                    let _ =
                        auv_runtime::waiter::wait_readable(&[fd], (deadline - now).min(50_000_000));
                }
                None => std::thread::sleep(std::time::Duration::from_millis(5)),
            }
        }
    }
}
