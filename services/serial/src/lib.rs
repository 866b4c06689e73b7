//! A serial port that comes back: opened with the `serialport` crate (so a real RS-232/RS-485
//! adapter and a simulator's pty behave the same), reopened with backoff when it vanishes
//! (adapter unplugged, simulator restarted), and read without blocking.

use auv_runtime::config::FieldError;
use auv_runtime::readiness::EdgeReadiness;
use serde::Deserialize;
use serialport::{DataBits, FlowControl, Parity, SerialPort, StopBits, TTYPort};
use std::os::fd::AsRawFd;
use std::time::Duration;
use tracing::{info, warn};

const MS: u64 = 1_000_000;

/// How to open a port: the `[DRIVER.serial]` table of the config, overridden by `--port` and
/// `--baud`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PortSettings {
    /// The device path (`/dev/ttyUSB0`, a simulator's pty link); empty: must come from `--port`.
    pub path: String,
    /// Line rate (bit/s).
    pub baud: u32,
    /// `none`, `odd` or `even`.
    pub parity: String,
    /// 5, 6, 7 or 8.
    pub data_bits: u8,
    /// 1 or 2.
    pub stop_bits: u8,
    /// `none`, `hardware` (RTS/CTS) or `software` (XON/XOFF).
    pub flow_control: String,
    /// First delay before reopening a lost or missing port (ms), doubling up to `reopen_max_ms`.
    pub reopen_initial_ms: u64,
    /// Longest delay between reopen attempts (ms).
    pub reopen_max_ms: u64,
}

impl Default for PortSettings {
    fn default() -> Self {
        Self {
            path: String::new(),
            baud: 115_200,
            parity: "none".into(),
            data_bits: 8,
            stop_bits: 1,
            flow_control: "none".into(),
            reopen_initial_ms: 100,
            reopen_max_ms: 2000,
        }
    }
}

/// The longest reopen delay accepted (ms): an hour, far from where ms → ns overflows.
pub const MAX_REOPEN_MS: u64 = 3_600_000;

impl PortSettings {
    /// The defaults at another line rate.
    pub fn with_baud(baud: u32) -> Self {
        Self {
            baud,
            ..Self::default()
        }
    }

    /// Checks the settings (the path only when `need_path`: it may still come from `--port`);
    /// the error names the field.
    pub fn validate(&self, need_path: bool) -> Result<(), FieldError> {
        if need_path && self.path.is_empty() {
            return Err(FieldError::new(
                "path",
                "no serial port given: use --port PATH, or `path` in the section's [serial] table",
            ));
        }
        if self.baud == 0 {
            return Err(FieldError::new("baud", "must be positive (bit/s)"));
        }
        self.parity()?;
        self.data_bits()?;
        self.stop_bits()?;
        self.flow_control()?;
        if self.reopen_initial_ms == 0 || self.reopen_max_ms < self.reopen_initial_ms {
            return Err(FieldError::new(
                "reopen_max_ms",
                "need 0 < reopen_initial_ms <= reopen_max_ms",
            ));
        }
        if self.reopen_max_ms > MAX_REOPEN_MS {
            return Err(FieldError::new(
                "reopen_max_ms",
                format!(
                    "must be at most {MAX_REOPEN_MS} ms, got {}",
                    self.reopen_max_ms
                ),
            ));
        }
        Ok(())
    }

    fn parity(&self) -> Result<Parity, FieldError> {
        match self.parity.as_str() {
            "none" => Ok(Parity::None),
            "odd" => Ok(Parity::Odd),
            "even" => Ok(Parity::Even),
            other => Err(FieldError::new(
                "parity",
                format!("`{other}` is not none, odd or even"),
            )),
        }
    }

    fn data_bits(&self) -> Result<DataBits, FieldError> {
        match self.data_bits {
            5 => Ok(DataBits::Five),
            6 => Ok(DataBits::Six),
            7 => Ok(DataBits::Seven),
            8 => Ok(DataBits::Eight),
            other => Err(FieldError::new(
                "data_bits",
                format!("{other} is not 5, 6, 7 or 8"),
            )),
        }
    }

    fn stop_bits(&self) -> Result<StopBits, FieldError> {
        match self.stop_bits {
            1 => Ok(StopBits::One),
            2 => Ok(StopBits::Two),
            other => Err(FieldError::new(
                "stop_bits",
                format!("{other} is not 1 or 2"),
            )),
        }
    }

    fn flow_control(&self) -> Result<FlowControl, FieldError> {
        match self.flow_control.as_str() {
            "none" => Ok(FlowControl::None),
            "hardware" => Ok(FlowControl::Hardware),
            "software" => Ok(FlowControl::Software),
            other => Err(FieldError::new(
                "flow_control",
                format!("`{other}` is not none, hardware or software"),
            )),
        }
    }

    /// The time one character takes on the line (start, data, parity and stop bits), ns.
    pub fn char_time_ns(&self) -> u64 {
        let bits = 1
            + u64::from(self.data_bits)
            + u64::from(self.parity != "none")
            + u64::from(self.stop_bits);
        bits * 1_000_000_000 / u64::from(self.baud.max(1))
    }
}

/// A `[DRIVER.serial]` table as written: the fields given override the driver's own defaults
/// (a table that sets only `path` keeps the driver's baud rate).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PortSettingsPatch {
    path: Option<String>,
    baud: Option<u32>,
    parity: Option<String>,
    data_bits: Option<u8>,
    stop_bits: Option<u8>,
    flow_control: Option<String>,
    reopen_initial_ms: Option<u64>,
    reopen_max_ms: Option<u64>,
}

impl PortSettings {
    /// Deserialises a table over `base`: absent fields keep `base`'s values.
    pub fn patch<'de, D: serde::Deserializer<'de>>(
        deserializer: D,
        base: PortSettings,
    ) -> Result<PortSettings, D::Error> {
        let p = PortSettingsPatch::deserialize(deserializer)?;
        Ok(PortSettings {
            path: p.path.unwrap_or(base.path),
            baud: p.baud.unwrap_or(base.baud),
            parity: p.parity.unwrap_or(base.parity),
            data_bits: p.data_bits.unwrap_or(base.data_bits),
            stop_bits: p.stop_bits.unwrap_or(base.stop_bits),
            flow_control: p.flow_control.unwrap_or(base.flow_control),
            reopen_initial_ms: p.reopen_initial_ms.unwrap_or(base.reopen_initial_ms),
            reopen_max_ms: p.reopen_max_ms.unwrap_or(base.reopen_max_ms),
        })
    }
}

/// What a read gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadOutcome {
    /// This many bytes.
    Data(usize),
    /// Nothing waiting.
    Nothing,
    /// The port went away; it is closed and will be reopened.
    Lost,
}

/// What a write gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteOutcome {
    /// All of it.
    Written,
    /// The output buffer was full: this many bytes were dropped.
    Dropped(usize),
    /// The port is closed or went away.
    Lost,
}

/// A serial port that is reopened with backoff whenever it is lost.
pub struct SerialLink {
    settings: PortSettings,
    port: Option<TTYPort>,
    /// Input and hang-up of the open port, from its wake-ups.
    readiness: Option<EdgeReadiness>,
    next_attempt_ns: u64,
    backoff_ns: u64,
    /// Times the port was (re)opened.
    pub opens: u64,
    /// Times it was lost after being open.
    pub losses: u64,
    last_error: Option<String>,
}

impl SerialLink {
    pub fn new(settings: PortSettings) -> Self {
        let backoff_ns = settings.reopen_initial_ms * MS;
        Self {
            settings,
            port: None,
            readiness: None,
            next_attempt_ns: 0,
            backoff_ns,
            opens: 0,
            losses: 0,
            last_error: None,
        }
    }

    pub fn settings(&self) -> &PortSettings {
        &self.settings
    }

    pub fn is_open(&self) -> bool {
        self.port.is_some()
    }

    /// The open port's descriptor.
    pub fn fd(&self) -> Option<i32> {
        self.port.as_ref().map(|p| p.as_raw_fd())
    }

    /// Why the last open failed, while the port is closed.
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// Opens the port if it is closed and its backoff has passed. Returns true when it was
    /// opened by this call.
    pub fn try_open(&mut self, now_ns: u64) -> bool {
        if self.port.is_some() || now_ns < self.next_attempt_ns {
            return false;
        }
        let s = &self.settings;
        let builder = serialport::new(s.path.as_str(), s.baud)
            .parity(s.parity().unwrap_or(Parity::None))
            .data_bits(s.data_bits().unwrap_or(DataBits::Eight))
            .stop_bits(s.stop_bits().unwrap_or(StopBits::One))
            .flow_control(s.flow_control().unwrap_or(FlowControl::None))
            .timeout(Duration::ZERO);
        let opened = builder
            .open_native()
            .map_err(|e| e.to_string())
            .and_then(|port| {
                // Whatever a device sent before we listened is stale.
                let _ = port.clear(serialport::ClearBuffer::Input);
                let readiness = nonblocking(port.as_raw_fd())
                    .and_then(|()| EdgeReadiness::new(port.as_raw_fd()))
                    .map_err(|e| format!("cannot watch the port: {e}"))?;
                Ok((port, readiness))
            });
        match opened {
            Ok((port, readiness)) => {
                info!(port = %s.path, baud = s.baud, "serial port open");
                self.port = Some(port);
                self.readiness = Some(readiness);
                self.opens += 1;
                self.last_error = None;
                self.backoff_ns = self.settings.reopen_initial_ms * MS;
                true
            }
            Err(text) => {
                if self.last_error.as_deref() != Some(text.as_str()) {
                    warn!(
                        port = %s.path,
                        error = %text,
                        retry_ms = self.backoff_ns / MS,
                        "serial port unavailable; retrying with backoff"
                    );
                }
                self.last_error = Some(text);
                self.next_attempt_ns = now_ns + self.backoff_ns;
                self.backoff_ns = (self.backoff_ns * 2).min(self.settings.reopen_max_ms * MS);
                false
            }
        }
    }

    /// Closes the port (it is reopened by the next `try_open` after the backoff).
    pub fn close(&mut self, now_ns: u64, reason: &str) {
        self.readiness = None;
        if self.port.take().is_some() {
            self.losses += 1;
            warn!(port = %self.settings.path, reason, "serial port lost; reopening");
            self.next_attempt_ns = now_ns + self.backoff_ns;
        }
    }

    /// Everything waiting, read into `buffer` chunk by chunk and handed to `take`, until a
    /// read comes back short, empty, or with the port closed ([`SerialLink::read`]).
    pub fn read_available(&mut self, buffer: &mut [u8], now_ns: u64, mut take: impl FnMut(&[u8])) {
        while let ReadOutcome::Data(n) = self.read(buffer, now_ns) {
            take(&buffer[..n]);
            if n < buffer.len() {
                break;
            }
        }
    }

    /// Reads what is waiting, without blocking.
    ///
    /// The port is read only when its wake-ups said input arrived (an edge-triggered epoll,
    /// [`EdgeReadiness`]): a tty's `poll(2)` or `read(2)` that finds nothing first waits for
    /// the tty's normal-priority receive work, which a real-time loop must not do (see
    /// `auv_runtime::readiness`). Straight `read(2)` on the descriptor, not serialport's
    /// `Read`, which reports "no data" as a freshly boxed `io::Error` (three heap allocations
    /// each time).
    pub fn read(&mut self, buffer: &mut [u8], now_ns: u64) -> ReadOutcome {
        let (Some(port), Some(readiness)) = (self.port.as_ref(), self.readiness.as_mut()) else {
            return ReadOutcome::Lost;
        };
        let fd = port.as_raw_fd();
        let Some(n) = readiness.read(fd, buffer) else {
            if readiness.hung_up() {
                self.close(now_ns, "hang-up");
                return ReadOutcome::Lost;
            }
            return ReadOutcome::Nothing;
        };
        match n {
            0 => {
                // End of file: the other side (a pty's master) is gone.
                self.close(now_ns, "end of file");
                ReadOutcome::Lost
            }
            n if n > 0 => ReadOutcome::Data(n as usize),
            _ => {
                let error = std::io::Error::last_os_error();
                match error.kind() {
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted => {
                        ReadOutcome::Nothing
                    }
                    _ => {
                        self.close(now_ns, &error.to_string());
                        ReadOutcome::Lost
                    }
                }
            }
        }
    }

    /// Writes `bytes` (a request to the device) without blocking. Returns how it went: a full
    /// output buffer (nobody reading the other end) drops what did not fit, like a UART whose
    /// peer asserts no CTS; only an error (a hung-up port answers EIO) closes the port.
    /// Straight non-blocking `write(2)`, with no `poll(2)` first (a tty's poll can wait for its
    /// receive work, see [`read`](Self::read)), allocation-free like it.
    pub fn write(&mut self, bytes: &[u8], now_ns: u64) -> WriteOutcome {
        let Some(port) = self.port.as_ref() else {
            return WriteOutcome::Lost;
        };
        let fd = port.as_raw_fd();
        let mut rest = bytes;
        while !rest.is_empty() {
            // SAFETY: writes `rest`, a live slice, to a descriptor this link owns.
            let n = unsafe { libc::write(fd, rest.as_ptr().cast(), rest.len()) };
            if n > 0 {
                rest = rest.get(n as usize..).unwrap_or(&[]);
                continue;
            }
            if n == 0 {
                return WriteOutcome::Dropped(rest.len());
            }
            let error = std::io::Error::last_os_error();
            match error.kind() {
                std::io::ErrorKind::Interrupted => {}
                std::io::ErrorKind::WouldBlock => return WriteOutcome::Dropped(rest.len()),
                _ => {
                    self.close(now_ns, &error.to_string());
                    return WriteOutcome::Lost;
                }
            }
        }
        WriteOutcome::Written
    }
}

/// Puts `fd` in non-blocking mode (serialport leaves its ports blocking).
fn nonblocking(fd: i32) -> std::io::Result<()> {
    // SAFETY: fcntl on a descriptor the caller owns.
    unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags < 0 || libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) < 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}
