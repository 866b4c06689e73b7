//! The serial links between the emulated devices and their drivers: a [`Port`] (a pty, or an
//! in-memory pipe for tests), and the [`Link`] that sends whole frames through it with the
//! device's wire faults applied (silence, cut frames, flipped bytes).

use crate::faults::DeviceFaults;
use crate::pty::Pty;
use crate::sensors::Noise;
use ipc_types::{SimDevice, SimFaultKind};
use std::collections::VecDeque;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The device end of a serial line.
pub trait Port {
    /// Reads what the driver sent, without blocking; 0 when nothing is waiting.
    fn read(&mut self, buffer: &mut [u8]) -> usize;
    /// Writes what the device sends; returns the bytes accepted (0 while nobody listens; fewer
    /// than given when the driver does not keep up: the rest is lost, as in a UART overrun).
    fn write(&mut self, bytes: &[u8]) -> usize;
    /// Where a driver opens the other end, if anywhere.
    fn path(&self) -> Option<&Path> {
        None
    }
}

impl Port for Pty {
    fn read(&mut self, buffer: &mut [u8]) -> usize {
        Pty::read(self, buffer)
    }

    fn write(&mut self, bytes: &[u8]) -> usize {
        Pty::write(self, bytes)
    }

    fn path(&self) -> Option<&Path> {
        self.link().or(Some(self.slave_path()))
    }
}

/// Bytes in flight in both directions of an in-memory line.
#[derive(Debug, Default)]
struct Pipe {
    to_device: VecDeque<u8>,
    from_device: VecDeque<u8>,
}

/// The device end of an in-memory line (see [`MemoryPort::pair`]).
#[derive(Debug, Clone)]
pub struct MemoryPort {
    pipe: Arc<Mutex<Pipe>>,
}

/// The driver end of an in-memory line: what a test holds.
#[derive(Debug, Clone)]
pub struct MemoryHost {
    pipe: Arc<Mutex<Pipe>>,
}

impl MemoryPort {
    /// A line: the device end and the driver end.
    pub fn pair() -> (MemoryPort, MemoryHost) {
        let pipe = Arc::new(Mutex::new(Pipe::default()));
        (MemoryPort { pipe: pipe.clone() }, MemoryHost { pipe })
    }
}

impl Port for MemoryPort {
    fn read(&mut self, buffer: &mut [u8]) -> usize {
        let mut pipe = self.pipe.lock().unwrap_or_else(|e| e.into_inner());
        let n = buffer.len().min(pipe.to_device.len());
        for (slot, byte) in buffer.iter_mut().zip(pipe.to_device.drain(..n)) {
            *slot = byte;
        }
        n
    }

    fn write(&mut self, bytes: &[u8]) -> usize {
        let mut pipe = self.pipe.lock().unwrap_or_else(|e| e.into_inner());
        pipe.from_device.extend(bytes);
        bytes.len()
    }
}

impl MemoryHost {
    /// Sends bytes to the device.
    pub fn send(&self, bytes: &[u8]) {
        let mut pipe = self.pipe.lock().unwrap_or_else(|e| e.into_inner());
        pipe.to_device.extend(bytes);
    }

    /// Takes everything the device sent so far.
    pub fn take(&self) -> Vec<u8> {
        let mut pipe = self.pipe.lock().unwrap_or_else(|e| e.into_inner());
        pipe.from_device.drain(..).collect()
    }
}

/// One port per device, in [`SimDevice::ALL`] order.
pub struct DevicePorts {
    ports: Vec<Box<dyn Port>>,
}

impl DevicePorts {
    /// A pty per device, each linked at `dir/<device name>` (`dir` is created if missing).
    pub fn ptys(dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let mut ports: Vec<Box<dyn Port>> = Vec::with_capacity(SimDevice::ALL.len());
        for device in SimDevice::ALL {
            let link = dir.join(device.name());
            let pty = Pty::open(Some(&link)).map_err(|e| {
                io::Error::new(
                    e.kind(),
                    format!("pty for `{}` at {}: {e}", device.name(), link.display()),
                )
            })?;
            ports.push(Box::new(pty));
        }
        Ok(Self { ports })
    }

    /// In-memory lines; the driver ends are returned in [`SimDevice::ALL`] order.
    pub fn memory() -> (Self, Vec<MemoryHost>) {
        let (ports, hosts) = SimDevice::ALL
            .iter()
            .map(|_| {
                let (port, host) = MemoryPort::pair();
                (Box::new(port) as Box<dyn Port>, host)
            })
            .unzip();
        (Self { ports }, hosts)
    }

    /// Builds from any ports, one per device in [`SimDevice::ALL`] order.
    pub fn from_ports(ports: Vec<Box<dyn Port>>) -> Option<Self> {
        (ports.len() == SimDevice::ALL.len()).then_some(Self { ports })
    }

    pub(crate) fn into_ports(self) -> Vec<Box<dyn Port>> {
        self.ports
    }

    /// Where each device's driver connects, for the log.
    pub fn paths(&self) -> Vec<(SimDevice, Option<PathBuf>)> {
        SimDevice::ALL
            .iter()
            .zip(&self.ports)
            .map(|(d, p)| (*d, p.path().map(Path::to_owned)))
            .collect()
    }
}

/// Traffic counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames the device produced (including those damaged or silenced by a fault).
    pub frames: u64,
    /// Frames a dropout kept off the line.
    pub frames_silenced: u64,
    /// Frames damaged by a corruption or truncation fault.
    pub frames_damaged: u64,
    /// Bytes written to the line.
    pub bytes_sent: u64,
    /// Bytes that could not be written (nobody listening, or the driver not reading).
    pub bytes_lost: u64,
    /// Bytes received from the driver (including those a dropout discarded).
    pub bytes_received: u64,
}

/// A device's line: its port, a scratch buffer for one frame, and the noise that drives its
/// corruption fault.
pub struct Link {
    port: Box<dyn Port>,
    scratch: Vec<u8>,
    noise: Noise,
    stats: LinkStats,
}

impl Link {
    /// A link over `port`; `noise` draws the corrupted bytes.
    pub fn new(port: Box<dyn Port>, noise: Noise) -> Self {
        Self {
            port,
            scratch: Vec::with_capacity(4096),
            noise,
            stats: LinkStats::default(),
        }
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Reads what the driver sent into `buffer`; returns the count.
    pub fn read(&mut self, buffer: &mut [u8]) -> usize {
        let n = self.port.read(buffer);
        self.stats.bytes_received += n as u64;
        n
    }

    /// Where a driver opens the line.
    pub fn path(&self) -> Option<&Path> {
        self.port.path()
    }
}

/// What an emulator sends through: its link with the device's faults.
pub struct Tx<'a> {
    link: &'a mut Link,
    faults: &'a DeviceFaults,
}

impl<'a> Tx<'a> {
    pub fn new(link: &'a mut Link, faults: &'a DeviceFaults) -> Self {
        Self { link, faults }
    }

    /// True while a dropout fault keeps the device silent.
    pub fn silent(&self) -> bool {
        self.faults.is(SimFaultKind::Dropout)
    }

    /// Sends one frame: `encode` appends it to an empty scratch buffer; the truncation and
    /// corruption faults then damage it, and it is written whole. Nothing is sent (and
    /// `encode` is not called) during a dropout.
    pub fn frame(&mut self, encode: impl FnOnce(&mut Vec<u8>)) {
        let silent = self.silent();
        let link = &mut *self.link;
        link.stats.frames += 1;
        if silent {
            link.stats.frames_silenced += 1;
            return;
        }
        link.scratch.clear();
        encode(&mut link.scratch);
        if !self.faults.none() && self.faults.mangle(&mut link.scratch, &mut link.noise) > 0 {
            link.stats.frames_damaged += 1;
        }
        let written = link.port.write(&link.scratch);
        link.stats.bytes_sent += written as u64;
        link.stats.bytes_lost += (link.scratch.len() - written.min(link.scratch.len())) as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_pass_whole_and_faults_damage_or_silence_them() {
        let (port, host) = MemoryPort::pair();
        let mut link = Link::new(Box::new(port), Noise::new(1, 99));
        let mut faults = DeviceFaults::default();
        Tx::new(&mut link, &faults).frame(|out| out.extend_from_slice(b"hello"));
        assert_eq!(host.take(), b"hello");
        faults.apply(SimFaultKind::Truncate, 0.0, 0.0, 0.0);
        Tx::new(&mut link, &faults).frame(|out| out.extend_from_slice(b"0123456789"));
        assert_eq!(host.take(), b"01234");
        faults.apply(SimFaultKind::Dropout, 1.0, 0.0, 0.0);
        Tx::new(&mut link, &faults).frame(|_| panic!("not encoded during a dropout"));
        assert!(host.take().is_empty());
        let stats = link.stats();
        assert_eq!(
            (stats.frames, stats.frames_silenced, stats.frames_damaged),
            (3, 1, 1)
        );
        host.send(b"abc");
        let mut buffer = [0u8; 8];
        assert_eq!(link.read(&mut buffer), 3);
        assert_eq!(&buffer[..3], b"abc");
    }
}
